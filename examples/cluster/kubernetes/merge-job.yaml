# The merge of sweep-job.yaml's shards (apply it once `kubectl wait --for=condition=complete
# job/sightline-sweep` has returned): `sightline sweep merge OUT/shards/* --out OUT/merged`.
apiVersion: batch/v1
kind: Job
metadata:
  name: sightline-sweep-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: sightline:latest
          env:
            - name: OUT
              value: /results/blob-speed
          command: ["/bin/sh", "-c"]
          args:
            - exec sightline sweep merge "$OUT"/shards/* --out "$OUT/merged" --force
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: sightline-results
