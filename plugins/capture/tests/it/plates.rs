//! Force plates: every shared C3D with plates against ezc3d's force-platform extraction, the
//! walking trials against OpenSim's exports, and the centre of pressure of every loaded plate
//! inside that plate.
//!
//! Needs `pip install ezc3d` and the shared data: without them the tests print why they skip,
//! and fail under `BIPMIRROR_STRICT=1` (CI).

use crate::files::{c3d_files, python_dump};
use bip_capture::files::{self, ForcePlates, PlateType, ReadOptions, Recording};
use nalgebra::Vector3;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Kistler (type 3) plates whose `ORIGIN` has a positive depth: ezc3d negates the sensor
/// offsets a and b with it, which mirrors the centre of pressure through the plate's centre (and
/// changes the moments); we negate the depth only. Only the force is compared with ezc3d here;
/// `centre_of_pressure_lies_under_a_foot` shows which is right.
const EZC3D_KISTLER_ORIGIN: [&str; 2] = ["Capture0002.c3d", "Walking_Hybrid_1_1.c3d"];

/// Files without `ANALOG:RATE` (BTS sample28, type 1 plates): ezc3d then finds no analog data and
/// extracts plates of 0 samples; we take the rate from the header (see `docs/formats.md`).
const EZC3D_NO_ANALOG: [&str; 2] = ["dynamic.C3D", "type1.C3D"];

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

fn read(path: &Path) -> (Recording, ForcePlates) {
    files::read_with_plates(path, &ReadOptions::default()).unwrap()
}

fn vec3(v: &Value) -> Option<Vector3<f64>> {
    let a = v.as_array()?;
    Some(Vector3::new(a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?))
}

/// `a` equals `b` within `rel` of the larger magnitude plus `abs`.
fn near(a: Vector3<f64>, b: Vector3<f64>, rel: f64, abs: f64) -> bool {
    (a - b).amax() <= abs + rel * a.amax().max(b.amax())
}

/// The shared C3D files that have force plates, with what we read of them.
fn files_with_plates(dir: &Path) -> Vec<(PathBuf, ForcePlates)> {
    c3d_files(dir)
        .into_iter()
        .filter_map(|f| {
            let (_, fp) = files::read_with_plates(&f, &ReadOptions::default()).ok()?;
            (!fp.plates.is_empty()).then_some((f, fp))
        })
        .collect()
}

#[test]
fn force_plates_agree_with_ezc3d_on_every_shared_c3d_with_plates() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let with_plates = files_with_plates(&dir);
    assert!(
        with_plates.len() >= 30,
        "{} files with plates",
        with_plates.len()
    );
    if !bip_testkit::python(&["ezc3d", "numpy"]) {
        return;
    }
    let paths: Vec<PathBuf> = with_plates.iter().map(|(p, _)| p.clone()).collect();
    let dumps = python_dump("ezc3d_plates.py", &paths);
    assert_eq!(dumps.len(), paths.len());
    let (mut files_compared, mut samples, mut cops) = (0, 0usize, 0usize);
    let (mut problems, mut signs) = (Vec::new(), Vec::new());
    for ((path, fp), d) in with_plates.iter().zip(&dumps) {
        let name = name(path);
        if d["ok"] != Value::Bool(true) {
            // ezc3d 1.7.2 reads no SGI/MIPS file (the SGI twins equal their Intel ones, files.rs).
            let e = d["error"].as_str().unwrap_or("");
            if !e.contains("MIPS") {
                problems.push(format!("{name}: ezc3d fails: {e}"));
            }
            continue;
        }
        let ez = d["plates"].as_array().unwrap();
        if ez.len() != fp.plates.len() {
            problems.push(format!(
                "{name}: {} plates vs ezc3d {}",
                fp.plates.len(),
                ez.len()
            ));
            continue;
        }
        if EZC3D_NO_ANALOG.contains(&name.as_str()) {
            assert!(ez.iter().all(|p| p["n_samples"] == 0), "{name}");
            assert!(fp.n_samples() > 0, "{name}");
            continue;
        }
        let mut file_ok = true;
        for (k, (plate, e)) in fp.plates.iter().zip(ez).enumerate() {
            if e["n_samples"].as_u64() != Some(fp.n_samples() as u64) {
                problems.push(format!(
                    "{name} plate {k}: {} samples vs {}",
                    fp.n_samples(),
                    e["n_samples"]
                ));
                file_ok = false;
                continue;
            }
            let unit_m = if e["unit_position"] == "m" {
                1.0
            } else {
                0.001
            };
            let s = plate.sign;
            signs.push(s);
            for (j, idx) in e["samples"].as_array().unwrap().iter().enumerate() {
                let idx = idx.as_u64().unwrap() as usize;
                let Some(ours) = fp.sample(k, idx) else {
                    problems.push(format!("{name} plate {k} sample {idx}: none"));
                    continue;
                };
                samples += 1;
                let mut bad = |what: &str, a: Vector3<f64>, b: Option<Vector3<f64>>| {
                    problems.push(format!(
                        "{name} plate {k} sample {idx} {what}: {a:?} vs ezc3d {b:?}"
                    ));
                    file_ok = false;
                };
                let f = ours.force * s;
                match vec3(&e["force"][j]) {
                    Some(ef) if near(f, ef, 1e-6, 1e-6) => {}
                    other => bad("force", f, other),
                }
                if EZC3D_KISTLER_ORIGIN.contains(&name.as_str()) {
                    continue;
                }
                // ezc3d's type 1 moment is F × CoP − Tz, not a moment about the centre.
                if plate.kind != PlateType::ForcePosition {
                    let m = ours.moment * s / unit_m;
                    match vec3(&e["moment"][j]) {
                        Some(em) if near(m, em, 1e-6, 1e-6) => {}
                        other => bad("moment", m, other),
                    }
                }
                if let (Some(cop), Some(free)) = (ours.cop, ours.free_moment) {
                    cops += 1;
                    let c = cop.coords / unit_m;
                    match vec3(&e["cop"][j]) {
                        Some(ec) if near(c, ec, 1e-6, 1e-6) => {}
                        other => bad("centre of pressure", c, other),
                    }
                    let t = Vector3::new(free * s / unit_m, 0.0, 0.0);
                    match vec3(&e["tz"][j]).map(|tz| Vector3::new(fp.up.dot(&tz), 0.0, 0.0)) {
                        Some(et) if near(t, et, 1e-6, 1e-6) => {}
                        other => bad("free moment", t, other),
                    }
                }
            }
        }
        files_compared += usize::from(file_ok);
    }
    println!(
        "agree with ezc3d on {files_compared} of {} files with plates: {samples} plate samples, {cops} centres of pressure",
        paths.len()
    );
    let reversed = signs.iter().filter(|&&s| s < 0.0).count();
    println!(
        "{reversed} of {} plates give the load rather than the reaction",
        signs.len()
    );
    problems.truncate(20);
    assert!(problems.is_empty(), "{problems:#?}");
    assert!(
        files_compared >= 25 && cops > 2000,
        "{files_compared} files, {cops} CoPs"
    );
}

/// Every plate under a foot (vertical force over 200 N) has its centre of pressure on the plate
/// (within 2 cm of its edges): the moments' unit and the axes are right.
#[test]
fn loaded_plates_have_their_centre_of_pressure_on_the_plate() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let (mut checked, mut problems) = (0usize, Vec::new());
    for (path, fp) in files_with_plates(&dir) {
        for (k, plate) in fp.plates.iter().enumerate() {
            let half = |axis: usize| {
                plate
                    .corners
                    .iter()
                    .map(|c| (plate.rotation.transpose() * (c - plate.centre))[axis].abs())
                    .fold(0.0, f64::max)
            };
            let (hx, hy) = (half(0) + 0.02, half(1) + 0.02);
            let (mut loaded, mut off) = (0usize, 0usize);
            for s in 0..fp.n_samples() {
                let Some(p) = fp.sample(k, s) else { continue };
                if p.force.dot(&fp.up) < 200.0 {
                    continue;
                }
                loaded += 1;
                let r = plate.rotation.transpose() * (p.cop.unwrap() - plate.centre);
                off += usize::from(r.x.abs() > hx || r.y.abs() > hy);
            }
            checked += loaded;
            // A few samples at heel strike and toe off may sit just outside.
            if off * 50 > loaded {
                problems.push(format!(
                    "{} plate {k}: {off} of {loaded} loaded samples off the plate",
                    name(&path)
                ));
            }
        }
    }
    println!("{checked} loaded samples checked");
    assert!(problems.is_empty(), "{problems:#?}");
    assert!(checked > 20_000, "{checked}");
}

/// OpenSim's `std_walkingN_grfs.sto` (its C3DFileAdapter test, `ForceLocation::Origin`): force,
/// the plate's surface centre and the moment about it, in the lab frame, N and mm, every 100th
/// analog sample, raw (no filter, no threshold).
#[test]
fn walking_forces_equal_opensims_exports() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let base = dir.join("walking/opensim-core-c3d");
    for n in [2, 5] {
        let (rec, fp) = read(&base.join(format!("walking{n}.c3d")));
        assert_eq!((fp.plates.len(), fp.rate_hz), (2, 2000.0));
        assert_eq!(fp.n_samples(), rec.analog.as_ref().unwrap().n_samples());
        let sto = base.join(format!("reference/std_walking{n}_grfs.sto"));
        let text = std::fs::read_to_string(&sto).unwrap();
        let table = files::sto::read(text.as_bytes()).unwrap();
        let col = |c: &str| table.index(c).unwrap();
        let mut rows = 0;
        for v in &table.rows {
            let s = (v[0] * fp.rate_hz).round() as usize;
            for (k, plate) in fp.plates.iter().enumerate() {
                let get = |q: &str| {
                    Vector3::new(
                        v[col(&format!("{q}{}_1", k + 1))],
                        v[col(&format!("{q}{}_2", k + 1))],
                        v[col(&format!("{q}{}_3", k + 1))],
                    )
                };
                let ours = fp.sample(k, s).unwrap();
                let (f, p, m) = (
                    ours.force * plate.sign,
                    plate.centre.coords * 1e3,
                    ours.moment * plate.sign * 1e3,
                );
                assert!(
                    near(f, get("f"), 1e-6, 1e-5),
                    "walking{n} t={} plate {k}: {f:?} vs {:?}",
                    v[0],
                    get("f")
                );
                assert!(
                    near(p, get("p"), 1e-6, 1e-4),
                    "walking{n} plate {k}: {p:?} vs {:?}",
                    get("p")
                );
                assert!(
                    near(m, get("m"), 1e-6, 1e-3),
                    "walking{n} t={} plate {k}: {m:?} vs {:?}",
                    v[0],
                    get("m")
                );
            }
            rows += 1;
        }
        let declared: usize = text
            .lines()
            .find_map(|l| l.strip_prefix("datarows "))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(rows, declared, "walking{n}");
        // In the lab axes the plates' corners give, the channels already make the reaction: it
        // points up under a foot.
        assert!(fp.plates.iter().all(|p| p.sign == 1.0));
        let peak = (0..fp.n_samples())
            .filter_map(|s| fp.sample(0, s))
            .map(|p| p.force.dot(&fp.up))
            .fold(f64::MIN, f64::max);
        assert!(
            (500.0..1500.0).contains(&peak),
            "walking{n}: peak vertical force {peak} N"
        );
    }
}

/// Under a foot (vertical force over 300 N), the centre of pressure lies within a few centimetres
/// of a foot marker (heel, toe, metatarsal, ankle) in the horizontal plane, on the trials that
/// have them: the AMTI plates of walking2/walking5 and sample26's Kistler plates.
#[test]
fn centre_of_pressure_lies_under_a_foot() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    for file in [
        "walking/opensim-core-c3d/walking2.c3d",
        "walking/opensim-core-c3d/walking5.c3d",
        "c3d/c3d.org/sample26/Capture0002.c3d",
        "c3d/c3d.org/sample26/Walking_Hybrid_1_1.c3d",
    ] {
        let (rec, lab) = read(&dir.join(file));
        let fp = lab.to_model(&rec.source.conversion);
        let feet: Vec<usize> = rec
            .labels
            .iter()
            .enumerate()
            .filter(|(_, l)| {
                let l = l.to_ascii_uppercase();
                ["HEE", "TOE", "MT", "CAL", "ANK"]
                    .iter()
                    .any(|k| l.contains(k))
            })
            .map(|(i, _)| i)
            .collect();
        assert!(feet.len() >= 4, "{file}: foot markers {feet:?}");
        for k in 0..fp.plates.len() {
            let mut dist: Vec<f64> = (0..rec.frames.len())
                .step_by(5)
                .filter_map(|f| {
                    let s = fp.at_frame(k, f)?;
                    let cop = s.cop.filter(|_| s.force.y > 300.0)?;
                    feet.iter()
                        .filter_map(|&m| rec.frames[f].markers[m])
                        .map(|p| (p.x - cop.x).hypot(p.z - cop.z))
                        .reduce(f64::min)
                })
                .collect();
            assert!(
                dist.len() >= 10,
                "{file} plate {k}: {} loaded frames",
                dist.len()
            );
            dist.sort_by(f64::total_cmp);
            let median = dist[dist.len() / 2];
            println!(
                "{file} plate {k}: median {:.0} mm from a foot marker",
                1e3 * median
            );
            assert!(
                median < 0.06,
                "{file} plate {k}: median {median} m from a foot marker"
            );
        }
    }
}
