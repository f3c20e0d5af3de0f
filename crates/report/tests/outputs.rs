//! Every kind of output written into a temporary directory and checked from the outside.

use std::fs;
use std::path::Path;
use std::time::{Duration, UNIX_EPOCH};

use sightline_report::{
    band_plot, line_plot, read_csv, rfc3339_utc, scatter_plot, sha256_hex, write_atomic, write_csv,
    BandSeries, Cell, FileEntry, LineSeries, Manifest, OutputDir, ReportError, RunInfo,
    ScatterSeries, Table, MANIFEST_FILE,
};

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Names of all files left in `dir` that look temporary.
fn temp_files(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

fn check_png(path: &Path) {
    let bytes = fs::read(path).unwrap();
    assert!(bytes.len() > 1000, "{} is too small", path.display());
    assert_eq!(
        bytes[..8],
        PNG_SIGNATURE,
        "{} lacks the PNG signature",
        path.display()
    );
    // IHDR: width and height, big-endian, at bytes 16..24.
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((w, h), (1000, 600));
}

fn check_svg(path: &Path, texts: &[&str]) {
    let svg = fs::read_to_string(path).unwrap();
    assert!(svg.starts_with("<svg"), "{} is not an SVG", path.display());
    for t in texts {
        assert!(svg.contains(t), "{} lacks the text {t:?}", path.display());
    }
}

fn bands() -> Vec<BandSeries> {
    let x: Vec<f64> = (0..50).map(f64::from).collect();
    ["robust L1", "nominal LQG"]
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let m: Vec<f64> = x.iter().map(|t| 0.1 * (i + 1) as f64 + 0.002 * t).collect();
            BandSeries {
                label: (*name).into(),
                x: x.clone(),
                lower: m.iter().map(|v| 0.8 * v).collect(),
                upper: m.iter().map(|v| 1.3 * v).collect(),
                median: m,
            }
        })
        .collect()
}

#[test]
fn band_plot_writes_png_and_svg_with_labels() {
    let dir = tempfile::tempdir().unwrap();
    for log_y in [false, true] {
        let stem = dir.path().join(format!("bands_{log_y}"));
        let files = band_plot(
            &stem,
            "Tracking error of rollouts",
            "time step k",
            "tracking error (m)",
            &bands(),
            Some((0.55, "certified bound".into())),
            log_y,
        )
        .unwrap();
        assert_eq!(files.png, dir.path().join(format!("bands_{log_y}.png")));
        check_png(&files.png);
        check_svg(
            &files.svg,
            &[
                "Tracking error of rollouts",
                "time step k",
                "tracking error (m)",
                "robust L1",
                "nominal LQG",
                "certified bound",
            ],
        );
    }
    assert!(
        temp_files(dir.path()).is_empty(),
        "{:?}",
        temp_files(dir.path())
    );
}

#[test]
fn scatter_and_line_plots_write_png_and_svg_with_labels() {
    let dir = tempfile::tempdir().unwrap();
    let x: Vec<f64> = (0..300).map(|i| f64::from(i) / 300.0).collect();
    let y: Vec<f64> = x
        .iter()
        .map(|d| 0.05 + 0.5 * d * ((d * 37.0).sin().abs()))
        .collect();
    let scatter = [ScatterSeries {
        label: "test points".into(),
        x: x.clone(),
        y,
    }];
    let bound = [LineSeries::new("bound R0 + S d", vec![0.0, 1.0], vec![0.05, 0.55]).dashed()];
    let f = scatter_plot(
        dir.path().join("scatter"),
        "Error vs distance",
        "distance (m)",
        "error (m)",
        &scatter,
        &bound,
    )
    .unwrap();
    check_png(&f.png);
    check_svg(
        &f.svg,
        &[
            "Error vs distance",
            "distance (m)",
            "error (m)",
            "test points",
            "bound R0 + S d",
        ],
    );

    let g: Vec<f64> = (1..10).map(|i| f64::from(i) / 10.0).collect();
    let j: Vec<f64> = g.iter().map(|g| 1.0 / (g * (1.0 - g))).collect();
    let lines = [LineSeries::new("objective", g, j).with_markers()];
    let f = line_plot(
        dir.path().join("gamma"),
        "Objective vs gamma",
        "gamma (1)",
        "objective (m)",
        &lines,
        true,
    )
    .unwrap();
    check_png(&f.png);
    check_svg(
        &f.svg,
        &[
            "Objective vs gamma",
            "gamma (1)",
            "objective (m)",
            "objective",
        ],
    );
    assert!(temp_files(dir.path()).is_empty());
}

/// Dark pixels in the title strip: present with a title, absent without, so the bundled font
/// really draws glyphs (a missing font would leave the strip blank or fail).
#[test]
fn png_text_is_really_rendered() {
    let dir = tempfile::tempdir().unwrap();
    let dark_in_title_strip = |title: &str, name: &str| -> usize {
        let f = line_plot(
            dir.path().join(name),
            title,
            "x (s)",
            "y (m)",
            &[LineSeries::new("a", vec![0.0, 1.0], vec![0.0, 1.0])],
            false,
        )
        .unwrap();
        let img = image::open(&f.png).unwrap().to_rgb8();
        let mut dark = 0;
        for y in 0..30 {
            for x in 250..750 {
                let p = img.get_pixel(x, y);
                if p[0] < 100 && p[1] < 100 && p[2] < 100 {
                    dark += 1;
                }
            }
        }
        dark
    };
    let with = dark_in_title_strip("A title that is long enough to see", "with");
    let without = dark_in_title_strip("", "without");
    assert_eq!(without, 0);
    // A 500 x 30 strip with ~34 glyphs at ~17 px: well over 300 dark pixels (a handful per glyph
    // would already exceed 100).
    assert!(with > 300, "only {with} dark pixels in the title strip");
}

#[test]
fn bad_plot_data_is_rejected_without_leaving_files() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("bad");
    let mut b = bands();
    b[1].upper.pop();
    let e = band_plot(&stem, "t", "x", "y", &b, None, false).unwrap_err();
    assert!(
        matches!(e, ReportError::LengthMismatch { ref series, field: "upper", expected: 50, got: 49, .. } if series == "nominal LQG"),
        "{e}"
    );

    let mut b = bands();
    b[0].lower[3] = 0.0;
    let e = band_plot(&stem, "t", "x", "y", &b, None, true).unwrap_err();
    assert!(
        matches!(
            e,
            ReportError::NonPositiveOnLogAxis {
                field: "lower",
                index: 3,
                ..
            }
        ),
        "{e}"
    );
    // The same data are fine on a linear axis.
    band_plot(dir.path().join("linear_ok"), "t", "x", "y", &b, None, false).unwrap();

    let mut b = bands();
    b[0].median[7] = f64::NAN;
    let e = band_plot(&stem, "t", "x", "y", &b, None, false).unwrap_err();
    assert!(
        matches!(
            e,
            ReportError::NonFinite {
                field: "median",
                index: 7,
                ..
            }
        ),
        "{e}"
    );

    let mut b = bands();
    b[0].median[2] = b[0].upper[2] + 1.0;
    let e = band_plot(&stem, "t", "x", "y", &b, None, false).unwrap_err();
    assert!(matches!(e, ReportError::BandOrder { index: 2, .. }), "{e}");

    let e = band_plot(&stem, "t", "x", "y", &[], None, false).unwrap_err();
    assert!(matches!(e, ReportError::Empty { .. }), "{e}");

    let e = line_plot(
        &stem,
        "t",
        "x",
        "y",
        &[LineSeries::new("l", vec![1.0], vec![1.0, 2.0])],
        false,
    )
    .unwrap_err();
    assert!(
        matches!(e, ReportError::LengthMismatch { field: "y", .. }),
        "{e}"
    );

    assert!(!dir.path().join("bad.png").exists() && !dir.path().join("bad.svg").exists());
    assert!(temp_files(dir.path()).is_empty());
}

#[test]
fn band_from_samples_gives_known_quartiles() {
    // Five runs; at step k the values are {0, 1, 2, 3, 4} * (k + 1), given out of order.
    // Type-7 quartiles of 5 values are order statistics 1, 2, 3 exactly: (1, 2, 3) * (k + 1).
    let x: Vec<f64> = (0..4).map(f64::from).collect();
    let order = [3.0, 0.0, 4.0, 1.0, 2.0];
    let samples: Vec<Vec<f64>> = order
        .iter()
        .map(|r| x.iter().map(|k| r * (k + 1.0)).collect())
        .collect();
    let b = BandSeries::from_samples("s", x.clone(), &samples).unwrap();
    for k in 0..4 {
        let s = k as f64 + 1.0;
        // Linear interpolation at integer positions h = 1, 2, 3 has zero fractional part: exact.
        assert_eq!((b.lower[k], b.median[k], b.upper[k]), (s, 2.0 * s, 3.0 * s));
    }
    let e = BandSeries::from_samples("s", x.clone(), &[vec![1.0; 3]]).unwrap_err();
    assert!(matches!(
        e,
        ReportError::LengthMismatch {
            expected: 4,
            got: 3,
            ..
        }
    ));
    let e = BandSeries::from_samples("s", x, &[]).unwrap_err();
    assert!(matches!(e, ReportError::Empty { .. }));
}

#[test]
fn csv_round_trips_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cols.csv");
    let a = [
        0.1,
        1.0 / 3.0,
        -2.5e-300,
        5e-324,
        1.7976931348623157e308,
        0.0,
        -0.0,
        12345.678,
    ];
    let b = [
        1.0,
        2.0,
        3.0,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        1e-7,
        1e21,
    ];
    write_csv(&path, &["time, s", "err \"inf\""], &[&a, &b]).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), 1 + a.len());
    let back = read_csv(&path).unwrap();
    assert_eq!(back.header, ["time, s", "err \"inf\""]);
    // Shortest round-trip formatting is exact by construction: compare bit patterns.
    for (orig, read) in [(&a[..], &back.columns[0]), (&b[..], &back.columns[1])] {
        assert_eq!(orig.len(), read.len());
        for (x, y) in orig.iter().zip(read.iter()) {
            assert!(
                x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
                "{x} read back as {y}"
            );
        }
    }
    let e = write_csv(dir.path().join("bad.csv"), &["a", "b"], &[&a, &b[..3]]).unwrap_err();
    assert!(
        matches!(
            e,
            ReportError::LengthMismatch {
                expected: 8,
                got: 3,
                ..
            }
        ),
        "{e}"
    );
    fs::write(dir.path().join("broken.csv"), "a,b\n1,2\n3,x\n").unwrap();
    let e = read_csv(dir.path().join("broken.csv")).unwrap_err();
    assert!(matches!(e, ReportError::CsvParse { line: 3, .. }), "{e}");
    assert!(temp_files(dir.path()).is_empty());
}

#[test]
fn table_markdown_and_json_hold_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let mut t = Table::new(["controller", "T", "median (m)"]).with_markdown_digits(3);
    t.push_row(vec![
        "robust L1".into(),
        Cell::from(200usize),
        0.123456.into(),
    ])
    .unwrap();
    t.push_row(vec!["a|b".into(), Cell::Int(5), f64::NAN.into()])
        .unwrap();
    t.push_row(vec!["nominal LQG".into(), Cell::Int(-1), 12.0.into()])
        .unwrap();
    let e = t.push_row(vec!["short".into()]).unwrap_err();
    assert!(
        matches!(
            e,
            ReportError::RowLength {
                row: 3,
                expected: 3,
                got: 1
            }
        ),
        "{e}"
    );

    let (md, json) = t.write_both(dir.path().join("summary")).unwrap();
    let text = fs::read_to_string(&md).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        2 + 3,
        "header, separator and three rows:\n{text}"
    );
    // Every line has 4 unescaped pipes (3 columns); the escaped one in "a|b" does not count.
    for l in &lines {
        assert_eq!(l.replace("\\|", "").matches('|').count(), 4, "{l}");
    }
    assert!(
        lines[2].contains("0.123") && !lines[2].contains("0.1234"),
        "{}",
        lines[2]
    );
    assert!(
        lines[1].contains("---:"),
        "numeric columns are right-aligned: {}",
        lines[1]
    );

    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(
        v["columns"],
        serde_json::json!(["controller", "T", "median (m)"])
    );
    assert_eq!(v["rows"].as_array().unwrap().len(), 3);
    assert_eq!(v["rows"][0][1], 200);
    assert_eq!(v["rows"][0][2], 0.123456, "JSON keeps the full value");
    assert!(
        v["rows"][1][2].is_null(),
        "NaN has no JSON form and becomes null"
    );
    assert!(temp_files(dir.path()).is_empty());
}

#[test]
fn output_dir_refuses_earlier_results_unless_forced() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("run/nested");
    let out = OutputDir::create(&dir, false).unwrap();
    assert!(dir.is_dir());
    // A directory without a manifest (e.g. an interrupted run) can be reused.
    out.write_file("partial.txt", b"x").unwrap();
    let out = OutputDir::create(&dir, false).unwrap();
    let info = RunInfo {
        tool: "test".into(),
        version: "0".into(),
        command_line: vec!["test".into()],
        config: serde_json::json!({}),
        seeds: serde_json::json!({}),
    };
    Manifest::build(&out, info, UNIX_EPOCH, Duration::ZERO, &["partial.txt"])
        .unwrap()
        .write(&out)
        .unwrap();

    let e = OutputDir::create(&dir, false).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, ReportError::ResultsExist { dir: ref d } if d == &dir),
        "{msg}"
    );
    assert!(
        msg.contains("--force") && msg.contains(&dir.display().to_string()),
        "{msg}"
    );

    // Forced: allowed, and the old manifest is gone until the new run writes its own.
    OutputDir::create(&dir, true).unwrap();
    assert!(!dir.join(MANIFEST_FILE).exists());

    let file = base.path().join("plain_file");
    fs::write(&file, b"").unwrap();
    assert!(matches!(
        OutputDir::create(&file, true).unwrap_err(),
        ReportError::NotADirectory { .. }
    ));
}

#[test]
fn manifest_lists_files_with_sizes_and_digests_and_round_trips() {
    let base = tempfile::tempdir().unwrap();
    let out = OutputDir::create(base.path().join("out"), false).unwrap();
    let a = out.write_file("abc.txt", b"abc").unwrap();
    let sub = out.subdir("figs").unwrap();
    write_atomic(sub.join("data.bin"), &[0u8; 1000]).unwrap();
    let info = RunInfo {
        tool: "sightline".into(),
        version: "0.1.0".into(),
        command_line: vec!["sightline".into(), "run".into()],
        config: serde_json::json!({ "horizon": 200 }),
        seeds: serde_json::json!({ "data": 1, "rollouts": 2 }),
    };
    let started = UNIX_EPOCH + Duration::from_secs(1_700_000_000);
    let m = Manifest::build(
        &out,
        info,
        started,
        Duration::from_millis(1500),
        &[a.as_path(), Path::new("figs/data.bin")],
    )
    .unwrap();
    let path = m.write(&out).unwrap();
    assert_eq!(path, out.join("manifest.json"));
    let back = Manifest::read(&path).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.started_utc, "2023-11-14T22:13:20Z");
    assert_eq!(back.duration_seconds, 1.5); // 1500 ms is exactly representable
    assert_eq!(back.files[0].path, "abc.txt");
    assert_eq!(back.files[0].bytes, 3);
    // FIPS 180-2, appendix B.1: SHA-256("abc").
    assert_eq!(
        back.files[0].sha256,
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
    assert_eq!(back.files[1].path, "figs/data.bin");
    assert_eq!(back.files[1].bytes, 1000);
    assert!(back.changed_files(&out).unwrap().is_empty());
    fs::write(out.join("abc.txt"), b"abd").unwrap();
    assert_eq!(back.changed_files(&out).unwrap().len(), 1);

    let outside = base.path().join("elsewhere.txt");
    fs::write(&outside, b"").unwrap();
    assert!(matches!(
        FileEntry::from_file(out.path(), &outside).unwrap_err(),
        ReportError::OutsideOutputDir { .. }
    ));
    assert!(matches!(
        FileEntry::from_file(out.path(), "../elsewhere.txt").unwrap_err(),
        ReportError::OutsideOutputDir { .. }
    ));
    assert!(temp_files(out.path()).is_empty());
}

#[test]
fn sha256_and_rfc3339_match_published_values() {
    // FIPS 180-2 examples.
    assert_eq!(
        sha256_hex(b""),
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    );
    assert_eq!(
        sha256_hex(b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
    );
    let at = |s: u64| rfc3339_utc(UNIX_EPOCH + Duration::from_secs(s));
    assert_eq!(at(0), "1970-01-01T00:00:00Z");
    assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z"); // leap day of a 400-year leap year
    assert_eq!(at(951_868_800), "2000-03-01T00:00:00Z");
    assert_eq!(at(1_700_000_000), "2023-11-14T22:13:20Z");
    assert_eq!(at(4_107_542_399), "2100-02-28T23:59:59Z"); // 2100 is not a leap year
    assert_eq!(at(4_107_542_400), "2100-03-01T00:00:00Z");
}

#[test]
fn write_atomic_replaces_whole_files_and_cleans_up_on_failure() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.txt");
    write_atomic(&p, b"first version, longer").unwrap();
    write_atomic(&p, b"second").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"second");
    let missing = dir.path().join("no/such/dir/f.txt");
    let e = write_atomic(&missing, b"x").unwrap_err();
    assert!(matches!(e, ReportError::Io { .. }), "{e}");
    assert!(
        e.to_string().contains("no/such/dir"),
        "the error names the path: {e}"
    );
    assert!(temp_files(dir.path()).is_empty());
}
