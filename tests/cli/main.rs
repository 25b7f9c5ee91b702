//! The command-line tools run as the user runs them (the binary, no window: these tests build
//! without the `gui` feature): bad input gives one line naming the file (and the row), exit
//! code 1, never a panic.

mod sources;

use std::path::Path;
use std::process::{Command, Output};

fn bipmirror(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bipmirror"))
        .args(args)
        .output()
        .expect("run bipmirror")
}

/// Runs bipmirror, which must succeed, and reads its standard output as JSON.
fn json_of(args: &[&str]) -> serde_json::Value {
    let out = bipmirror(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// A posture CSV header (`time,q1..q25`) and `rows` rows of the standing posture, 100 Hz.
fn postures(rows: usize) -> String {
    let mut s = String::from("time");
    for i in 1..=25 {
        s.push_str(&format!(",q{i}"));
    }
    s.push('\n');
    let q = bip_model::standing();
    for k in 0..rows {
        s.push_str(&format!("{}", k as f64 * 0.01));
        for v in q {
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    s
}

/// Replaces field `col` (0 = time) of data row `row` (1 = the first after the header).
fn with_field(text: &str, row: usize, col: usize, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[row].split(',').collect();
    fields[col] = value;
    lines[row] = fields.join(",");
    lines.join("\n") + "\n"
}

/// `simulate` (and `dynamics inverse`) on `path` fails cleanly: exit code 1, one stderr line that
/// names the file and contains `expect`.
fn fails_cleanly(path: &Path, expect: &str) {
    let file = path.to_str().expect("UTF-8 temp path");
    let out_csv = path.with_extension("out.csv");
    let out_csv = out_csv.to_str().expect("UTF-8 temp path");
    for args in [
        vec!["simulate", file, "--json"],
        vec!["dynamics", "inverse", file, "-o", out_csv],
    ] {
        let out = bipmirror(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.contains(file) && stderr.contains(expect),
            "{args:?}: expected the file and {expect:?} in {stderr}"
        );
        assert!(out.stdout.is_empty(), "{args:?}: printed figures");
    }
}

#[test]
fn simulate_rejects_bad_input_with_one_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let good = postures(30);
    let cases: [(&str, Vec<u8>, &str); 8] = [
        ("empty.csv", Vec::new(), "empty"),
        ("header.csv", postures(0).into_bytes(), "no posture rows"),
        (
            "nan.csv",
            with_field(&good, 4, 6, "NaN").into_bytes(),
            "row 5: column q6",
        ),
        (
            "text.csv",
            with_field(&good, 2, 1, "abc").into_bytes(),
            "row 3: column q1",
        ),
        (
            "backwards.csv",
            with_field(&good, 10, 0, "0.02").into_bytes(),
            "row 11: time",
        ),
        (
            "short.csv",
            (good.clone() + "0.5,1,2\n").into_bytes(),
            "row 32",
        ),
        (
            "no-q25.csv",
            good.replace(",q25\n", ",x\n").into_bytes(),
            "no column \"q25\"",
        ),
        (
            "corrupt.c3d",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
                .collect(),
            "",
        ),
    ];
    for (name, bytes, expect) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).expect("write the input");
        fails_cleanly(&path, expect);
    }
    fails_cleanly(&dir.path().join("missing.csv"), "No such file");
}

#[test]
fn simulate_runs_a_good_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("standing.csv");
    std::fs::write(&path, postures(30)).expect("write the input");
    let out_csv = dir.path().join("sim.csv");
    let out = bipmirror(&[
        "simulate",
        path.to_str().expect("UTF-8 temp path"),
        "-o",
        out_csv.to_str().expect("UTF-8 temp path"),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON figures");
    assert_eq!(j["frames"], 30);
    assert!(j["fell_at_s"].is_null(), "{j}");
    let rows = std::fs::read_to_string(&out_csv).expect("the output CSV");
    assert_eq!(rows.lines().count(), 31);
}

/// A subject standing, out of the volume for a second, then back 2.5 m further on (as a
/// recording whose subject leaves and re-enters): `simulate` places the robot there again
/// instead of dragging it across.
#[test]
fn simulate_starts_again_after_a_gap_in_the_postures() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("gap.csv");
    let mut text = postures(200);
    for row in 1..=200 {
        let k = row - 1;
        let (t, x) = if k < 100 {
            (k as f64 * 0.01, 0.0)
        } else {
            (2.0 + (k - 100) as f64 * 0.01, 2.5)
        };
        text = with_field(&text, row, 0, &t.to_string());
        text = with_field(&text, row, 16, &x.to_string());
    }
    let j = simulate_json(&path, &text);
    assert_eq!(j["restarts_after_gaps"], 1, "{j}");
    assert!(j["fell_at_s"].is_null(), "{j}");
    let pelvis = j["tracking"]["pelvis_max_m"].as_f64().expect("pelvis max");
    assert!(pelvis < 0.05, "the robot was dragged {pelvis} m: {j}");
}

/// Writes `text` to `path` and returns `simulate PATH --json`'s figures (it must succeed).
fn simulate_json(path: &Path, text: &str) -> serde_json::Value {
    std::fs::write(path, text).expect("write the input");
    simulate_figures(path.to_str().expect("UTF-8"), &[])
}

/// `simulate INPUT --json [extra]`'s figures (it must succeed).
fn simulate_figures(input: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["simulate", input, "--json"];
    args.extend_from_slice(extra);
    let out = bipmirror(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON figures")
}

/// The simulated ground is the trial's (where its stance soles are), not the first posture's
/// lowest sole corner: a recording whose first row is a posture held before the subject came
/// into view (walking2.c3d: standing at the origin, its soles 2 cm above where the subject's
/// stand) is tracked on the subject's floor (it was 2 cm too high all along).
#[test]
fn simulate_stands_on_the_floor_of_the_trial() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("lower.csv");
    let mut text = postures(300);
    let height = bip_model::standing()[16];
    for row in 1..=300 {
        // The trunk sways (no row repeats the one before: none is taken as held).
        let sway = 0.05 * (std::f64::consts::PI * (row - 1) as f64 * 0.01).sin();
        text = with_field(&text, row, 15, &sway.to_string());
        if row > 1 {
            text = with_field(&text, row, 17, &(height - 0.02).to_string());
        }
    }
    let j = simulate_json(&path, &text);
    assert!(j["fell_at_s"].is_null(), "{j}");
    let pelvis = j["tracking"]["pelvis_rms_m"].as_f64().expect("pelvis RMS");
    assert!(pelvis < 0.008, "the pelvis was {pelvis} m off: {j}");
}

/// walking2.c3d mapped on BIP strikes the floor with BIP's heel corners (12 cm behind the ankle,
/// where a person's heel rolls under it) up to 2 cm deep: tracked as given, the simulated leg
/// stays that much too long at each heel strike and the pelvis is pushed up. With the feet turned
/// about the ankles out of the floor (the default) the pelvis follows far closer.
#[test]
fn simulate_turns_the_feet_of_a_real_trial_out_of_the_floor() {
    let Some(data) = bip_testkit::shared_data() else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let postures = dir.path().join("w2.csv");
    let postures = postures.to_str().expect("UTF-8");
    let trial = data.join("walking/opensim-core-c3d/walking2.c3d");
    let out = bipmirror(&["solve", trial.to_str().expect("UTF-8"), "-o", postures]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The recording, solved by `simulate`: only the frames whose markers determine the legs and
    // pelvis are simulated (the subject entering and leaving the volume, with 1–23 of its 44
    // markers, is not).
    let recording = trial.to_str().expect("UTF-8");
    let quick = ["--snapshot-every", "0"];
    let turned = simulate_figures(recording, &quick);
    let as_given = simulate_figures(recording, &["--snapshot-every", "0", "--feet-as-given"]);
    let pelvis = |j: &serde_json::Value| j["tracking"]["pelvis_rms_m"].as_f64().expect("RMS");
    let (p, p0) = (pelvis(&turned), pelvis(&as_given));
    assert!(turned["fell_at_s"].is_null(), "{turned}");
    assert!(p < 0.75 * p0, "pelvis {p} m turned, {p0} m as given");
    let joint = turned["tracking"]["joint_rms_deg"].as_f64().expect("RMS");
    assert!(joint < 2.0, "joints {joint}°");
    let fix = &turned["feet_turned"]["postures"];
    let deep = |k: &str| fix[k].as_f64().expect("depth");
    assert!(fix["rows"].as_u64().expect("rows") > 100, "{fix}");
    assert!(
        deep("depth_after_m") < 0.6 * deep("depth_before_m"),
        "{fix}"
    );
    assert_eq!(as_given["feet_turned"]["postures"]["rows"], 0);
    let untracked = turned["untracked_frames"]
        .as_u64()
        .expect("untracked frames");
    let frames = turned["frames"].as_u64().expect("frames");
    assert!(untracked > 300 && frames + untracked == 1249, "{turned}");
    // A posture file does not say which frames the markers determined: simulated whole, the
    // entry and exit with it, and tracked less closely.
    let every_frame = simulate_figures(postures, &quick);
    assert_eq!(every_frame["untracked_frames"], 0);
    assert!(
        p < pelvis(&every_frame),
        "pelvis {p} m, all frames {} m",
        pelvis(&every_frame)
    );
}

/// Column `name` of an OpenSim `.mot` file.
fn mot_column(text: &str, name: &str) -> Vec<f64> {
    bip_capture::files::sto::read(text.as_bytes())
        .expect("a storage table")
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// `y` sampled at `ts` on `t`, linearly.
fn interpolate(t: &[f64], y: &[f64], at: f64) -> f64 {
    let k = t.partition_point(|&x| x <= at).clamp(1, t.len() - 1);
    let w = ((at - t[k - 1]) / (t[k] - t[k - 1])).clamp(0.0, 1.0);
    y[k - 1] + w * (y[k] - y[k - 1])
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    cov / (var(a, ma) * var(b, mb)).sqrt()
}

/// OpenSim's subject01 walks on a treadmill: calibrated on its static trial and solved, its
/// inverse dynamics finds the belt, finds each foot's stance where the force plates say, with a
/// vertical force that follows theirs, and needs little residual (it needed 902 N RMS when the
/// stance foot, riding the belt at 1.1 m/s, was taken as sliding). Its `--report` is written.
#[test]
fn subject01_contacts_follow_its_force_plates() {
    let Some(data) = bip_testkit::shared_data() else {
        return;
    };
    let trial = data.join("walking/opensim-gait2354");
    let dir = tempfile::tempdir().expect("temp dir");
    let path = |name: &str| dir.path().join(name).to_str().expect("UTF-8").to_string();
    let arg = |p: std::path::PathBuf| p.to_str().expect("UTF-8").to_string();
    let (s01, scratch) = (path("s01.ron"), path("scratch.mot"));
    for args in [
        vec![
            "calibrate".to_string(),
            arg(trial.join("subject01_static.trc")),
            "-o".into(),
            path("s01.ron"),
        ],
        vec![
            "solve".into(),
            arg(trial.join("subject01_walk1.trc")),
            "--subject".into(),
            path("s01.ron"),
            "-o".into(),
            path("walk.csv"),
        ],
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = bipmirror(&args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // The acromia sit 78 mm further apart walking than in the static trial: the trunk's
    // markers are placed again on the walk (and said so), unless the offsets are kept as given,
    // when both acromia are dropped on every frame.
    let walk = arg(trial.join("subject01_walk1.trc"));
    let solved = |extra: &[&str]| {
        let mut args = vec!["solve", &walk, "--subject", &s01, "-o", &scratch, "--json"];
        args.extend(extra);
        let j = json_of(&args);
        let marker = |label: &str| {
            let m = j["markers"]
                .as_array()
                .expect("markers")
                .iter()
                .find(|m| m["label"] == label);
            let m = m.expect("a marker of the set");
            (
                m["frames_used"].as_u64().expect("frames"),
                m["residual_max_m"].as_f64().expect("max"),
            )
        };
        let replaced: Vec<String> = j["replaced_markers"]
            .as_array()
            .expect("replaced_markers")
            .iter()
            .map(|r| r["segment"].as_str().expect("segment").to_string())
            .collect();
        (replaced, marker("R.Acromium"), marker("L.Acromium"))
    };
    let (replaced, right, left) = solved(&[]);
    assert_eq!(replaced, ["trunk"]);
    assert!(
        right.0 == 151 && right.1 < 0.015 && left.1 < 0.015,
        "{right:?} {left:?}"
    );
    let (replaced, right, left) = solved(&["--subject-offsets-as-given"]);
    assert!(replaced.is_empty());
    // Both acromia off the static layout (to each other by 77 mm): outliers from 25 mm, never
    // used.
    assert!(right.0 == 0 && left.0 == 0, "{right:?} {left:?}");
    // `simulate` (and `dynamics inverse`, the same loader) solves the walk as `solve` does,
    // with the offsets placed again or, told so, as given: another trunk, another pelvis path.
    let pelvis = |extra: &[&str]| {
        let mut args = vec!["simulate", &walk, "--subject", &s01, "--json"];
        args.extend(extra);
        json_of(&args)["tracking"]["pelvis_rms_m"]
            .as_f64()
            .expect("pelvis RMS")
    };
    let (placed, given) = (pelvis(&[]), pelvis(&["--subject-offsets-as-given"]));
    assert!(
        (placed - given).abs() > 2e-4 && placed.max(given) < 0.01,
        "pelvis RMS {placed} m placed again, {given} m as given"
    );
    // The window takes it too (the same plan as `solve`), and refuses it alone as they do.
    for command in ["simulate", "view"] {
        let out = bipmirror(&[command, &walk, "--subject-offsets-as-given"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("--subject"),
            "{command}: {err}"
        );
    }
    let out = bipmirror(&[
        "dynamics",
        "inverse",
        &path("walk.csv"),
        "-o",
        &path("id.csv"),
        "--json",
        "--report",
        &path("report"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let belt = j["ground_velocity_m_s"][0].as_f64().expect("belt speed");
    assert!((-1.3..-1.0).contains(&belt), "belt {belt} m/s");
    let rms = j["residual"]["force_rms_n"].as_f64().expect("residual RMS");
    assert!(rms < 25.0, "residual force RMS {rms} N");
    let page = std::fs::read_to_string(path("report/inverse_dynamics.md")).expect("the report");
    assert!(
        page.contains("OpenSim's guidelines on this trial"),
        "{page}"
    );
    for png in [
        "residual_force",
        "residual_moment",
        "ground_force",
        "torques_right",
    ] {
        let bytes = std::fs::read(path(&format!("report/{png}.png"))).expect("a plot");
        assert!(bytes.starts_with(b"\x89PNG") && page.contains(&format!("({png}.png)")));
    }

    let id = std::fs::read_to_string(path("id.csv")).expect("the output");
    let mut lines = id.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect("column");
    let (t, r, l) = (col("time"), col("grf_r_y"), col("grf_l_y"));
    let rows: Vec<Vec<f64>> = lines
        .map(|line| line.split(',').map(|f| f.parse().unwrap_or(0.0)).collect())
        .collect();
    let grf = std::fs::read_to_string(trial.join("subject01_walk1_grf.mot")).expect("GRF");
    let plate_t = mot_column(&grf, "time");
    // subject01_walk1_grf.xml: ground_force_* is applied to calcn_r, 1_ground_force_* to calcn_l.
    for (ours, plate) in [(r, "ground_force_vy"), (l, "1_ground_force_vy")] {
        let fy = mot_column(&grf, plate);
        let theirs: Vec<f64> = rows
            .iter()
            .map(|x| interpolate(&plate_t, &fy, x[t]))
            .collect();
        let mine: Vec<f64> = rows.iter().map(|x| x[ours]).collect();
        let agree = theirs
            .iter()
            .zip(&mine)
            .filter(|(p, m)| (**p > 20.0) == (**m > 1.0))
            .count() as f64
            / rows.len() as f64;
        assert!(
            agree >= 0.9,
            "{plate}: stance agrees on {agree:.3} of the frames"
        );
        let r = correlation(&theirs, &mine);
        assert!(r >= 0.95, "{plate}: vertical force correlation {r:.3}");
    }

    // `simulate` solves the walk itself with the subject file as `solve --subject` did: the
    // same postures, so the same tracking, within the 1 cm.
    let tracking = |input: &str, extra: &[&str]| simulate_figures(input, extra)["tracking"].clone();
    let solved_here = tracking(&walk, &["--subject", &s01, "--snapshot-every", "0"]);
    assert_eq!(
        solved_here,
        tracking(&path("walk.csv"), &["--snapshot-every", "0"])
    );
    let pelvis = solved_here["pelvis_rms_m"].as_f64().expect("pelvis RMS");
    assert!(pelvis <= 0.01, "pelvis {pelvis} m");
}

/// A CSV marker table (model axes, metres) with these labels and two frames.
fn marker_csv(labels: &[&str]) -> String {
    let mut s = String::from("time");
    for l in labels {
        s.push_str(&format!(",{l}_x,{l}_y,{l}_z"));
    }
    s.push('\n');
    for k in 0..2 {
        s.push_str(&format!("{}", k as f64 * 0.01));
        for i in 0..labels.len() {
            s.push_str(&format!(",{k},1,0.{i}"));
        }
        s.push('\n');
    }
    s
}

/// `inspect` says which markers of the detected (or `--markers`) set the file has, lacks, and
/// which of its labels no marker of the set uses.
#[test]
fn inspect_names_the_found_missing_and_unused_markers_of_the_set() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("pig.csv");
    // Plug-in Gait's required lower body under a Vicon subject prefix, one of its optional
    // thigh markers, and a label of no set.
    let labels = [
        "Subject01:RASI",
        "Subject01:LASI",
        "Subject01:RKNE",
        "Subject01:LKNE",
        "Subject01:RANK",
        "Subject01:LANK",
        "Subject01:RTOE",
        "Subject01:LTOE",
        "Subject01:RTHI",
        "Subject01:Junk",
    ];
    std::fs::write(&path, marker_csv(&labels)).expect("write the table");
    let file = path.to_str().expect("UTF-8 temp path");
    let json = |args: &[&str]| -> serde_json::Value {
        let out = bipmirror(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("JSON")["marker_set"]
            .clone()
    };
    let names = |v: &serde_json::Value| -> Vec<String> {
        v.as_array()
            .expect("a list")
            .iter()
            .map(|s| s.as_str().expect("a label").to_string())
            .collect()
    };

    let m = json(&["inspect", file, "--json"]);
    assert_eq!(
        (&m["set"], &m["chosen"], &m["fits"]),
        (&"plug-in-gait".into(), &"detected".into(), &true.into()),
        "{m}"
    );
    let found = names(&m["found"]);
    assert_eq!(found.len(), 9, "{m}");
    assert!(found.iter().any(|l| l == "RTHI") && !found.iter().any(|l| l == "LTHI"));
    assert!(names(&m["missing_required"]).is_empty());
    assert!(
        names(&m["missing_optional"]).iter().any(|l| l == "LTHI"),
        "{m}"
    );
    assert_eq!(names(&m["unused"]), ["Subject01:Junk"]);
    assert!(m["note"].is_null());

    let m = json(&["inspect", file, "--json", "--markers", "report13"]);
    assert_eq!(
        (&m["set"], &m["chosen"], &m["fits"]),
        (&"report13".into(), &"markers".into(), &false.into()),
        "{m}"
    );
    assert!(names(&m["found"]).is_empty());
    assert_eq!(names(&m["missing_required"]).len(), 13);
    assert_eq!(names(&m["unused"]).len(), labels.len());

    let none = dir.path().join("none.csv");
    std::fs::write(&none, marker_csv(&["A", "B"])).expect("write the table");
    let out = bipmirror(&["inspect", none.to_str().expect("UTF-8 temp path")]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("(closest, does NOT fit)"), "{text}");
    assert!(
        text.contains("no built-in marker set fits these labels; closest:"),
        "{text}"
    );
    assert!(text.contains("unused") && text.contains(" A B\n"), "{text}");

    let out = bipmirror(&["inspect", file, "--markers", "no-such-set.ron"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no-such-set.ron") && !stderr.contains("panicked"),
        "{stderr}"
    );
}

/// Output into a pipe its reader closed early (`bipmirror inspect FILE | head -1`): the command
/// stops quietly with the status of a process that SIGPIPE ended, not a panic.
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("wide.csv");
    // A line per label: far more than a pipe holds (64 KiB) and the reader's buffer.
    let labels: Vec<String> = (0..5000).map(|i| format!("M{i:04}")).collect();
    let labels: Vec<&str> = labels.iter().map(String::as_str).collect();
    std::fs::write(&path, marker_csv(&labels)).expect("write the table");
    let mut child = Command::new(env!("CARGO_BIN_EXE_bipmirror"))
        .args(["inspect", path.to_str().expect("UTF-8 temp path")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run bipmirror");
    let mut first = String::new();
    // The reader is dropped at the end of this statement: the pipe closes mid-output.
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut first)
        .expect("the first line");
    assert!(first.starts_with("file: "), "{first}");
    let out = child.wait_with_output().expect("wait for bipmirror");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.is_empty(), "{stderr}");
    assert_eq!(out.status.code(), Some(141));
}
