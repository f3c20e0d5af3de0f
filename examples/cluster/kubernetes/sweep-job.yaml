# A sweep as a Kubernetes Indexed Job: pod k (0-based JOB_COMPLETION_INDEX) runs shard I = k + 1
# of N = completions (`sightline sweep --shard I/N`), writing to a shared volume; merge-job.yaml
# merges the shards when every pod has succeeded:
#
#   kubectl apply -f examples/cluster/kubernetes/sweep-job.yaml
#   kubectl wait --for=condition=complete job/sightline-sweep --timeout=6h
#   kubectl apply -f examples/cluster/kubernetes/merge-job.yaml
#
# Set `image` to an image with the `sightline` binary on PATH and the sweep files under
# /sweeps (for example built FROM debian with `cargo install --path crates/cli`), and
# `claimName` to a ReadWriteMany volume claim. Keep `completions` and SHARDS equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: sightline-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: sightline:latest
          env:
            - name: SHARDS
              value: "8"
            - name: SWEEP
              value: /sweeps/blob-speed.toml
            - name: OUT
              value: /results/blob-speed
            - name: RAYON_NUM_THREADS
              value: "2"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              I=$((JOB_COMPLETION_INDEX + 1)) &&
              mkdir -p "$OUT/shards" &&
              exec sightline sweep --config "$SWEEP" --out "$OUT/shards/$I" --shard "$I/$SHARDS" --force
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: sightline-results
