//! The report's numerical study on the synthetic subject: outcomes that could fail, on small
//! configurations (few postures, frames at 100 Hz).

use bip_study::StudyOptions;

fn quick() -> StudyOptions {
    StudyOptions {
        out_dir: None,
        postures: 4,
        frames: 5,
        rate_hz: 100.0,
        ..StudyOptions::default()
    }
}

/// The doublets whose hiding loses rank exactly at every walking posture, with the rank, as
/// the structural analysis of docs/study.md predicts:
/// * two of the four markers of a leg below the hip (knee, ankle, two toes): the other two give
///   at most 5 constraints on the 6 leg angles (both toes: the 2 ankle angles are unseen);
/// * hip and knee of one side: the pelvis may turn about the line other hip – lumbar centre;
/// * both hips; both knees (femur and tibia lengths no longer separate: 2 lost);
/// * two of the three trunk markers: the trunk turns about the line to the third.
const PREDICTED: [(&str, usize); 19] = [
    ("(2 1)", 23),
    ("(5 1)", 24),
    ("(5 2)", 24),
    ("(6 1)", 24),
    ("(6 2)", 24),
    ("(6 5)", 24),
    ("(7 6)", 24),
    ("(8 7)", 24),
    ("(9 6)", 23),
    ("(9 8)", 24),
    ("(10 9)", 24),
    ("(11 9)", 24),
    ("(11 10)", 24),
    ("(12 9)", 24),
    ("(12 10)", 24),
    ("(12 11)", 23),
    ("(18 16)", 24),
    ("(19 16)", 24),
    ("(19 18)", 24),
];

#[test]
fn a_single_hidden_tag_never_loses_rank() {
    let s = bip_study::tags::run(&quick()).expect("tags study");
    assert_eq!(s.tags.len(), 13);
    assert_eq!(
        s.rank_deficient, 0,
        "the report: one hidden tag keeps the rank full"
    );
    assert!(
        s.baseline.worst.angle_max_deg < 1e-6,
        "{:?}",
        s.baseline.worst
    );
    // Ankle tags are redundant with the foot and knee: hiding one changes nothing.
    for r in s
        .tags
        .iter()
        .filter(|r| r.hidden == [5] || r.hidden == [10])
    {
        assert!(r.worst.angle_max_deg < 1e-6, "{:?}", r);
    }
}

#[test]
fn doublets_lose_rank_exactly_where_the_analysis_predicts_and_tracking_holds() {
    let s = bip_study::doublets::run(&quick()).expect("doublets study");
    assert_eq!(s.doublets.len(), 78);
    let found: Vec<(String, usize)> = s
        .doublets
        .iter()
        .filter(|d| d.static_result.rank_walking < 25)
        .map(|d| (d.static_result.label(), d.static_result.rank_walking))
        .collect();
    let predicted: Vec<(String, usize)> =
        PREDICTED.iter().map(|(l, r)| (l.to_string(), *r)).collect();
    assert_eq!(found, predicted);
    // The Scilab-like rank of JᵀJ finds the same ones: exact losses are ~1e-16, not 1e-8.
    assert_eq!(s.rank_deficient_scilab, s.rank_deficient);
    for d in &s.doublets {
        let r = &d.static_result;
        // The report's other "rank drops" are near-singular configurations, not exact ones.
        if r.rank_walking == 25 && d.report_rank < 25 {
            assert!(
                r.inverse_condition < 1e-4,
                "{} σmin/σmax = {}",
                r.label(),
                r.inverse_condition
            );
        }
        assert!(d.gap.angle_max_deg.is_finite() && d.gap.pelvis_max_mm.is_finite());
        if r.rank_walking == 25 && d.gap.null_dofs == 0 {
            // Fully observed while tracking: the gap costs nothing.
            assert!(d.gap.angle_max_deg <= 1.0, "{}: {:?}", r.label(), d.gap);
        }
        if r.rank_walking < 25 && r.rank_pose_walking == 21 {
            // The lost direction lies in the body dimensions (both hips: the hip width; both
            // knees: femur against tibia), which the tracking solver has calibrated: it sees
            // all its 21 unknowns and the gap costs nothing.
            assert_eq!(d.gap.solver_rank_min, 21, "{}", r.label());
            assert!(d.gap.angle_max_deg <= 1.0, "{}: {:?}", r.label(), d.gap);
        } else if r.rank_walking < 25 {
            // The solver sees the loss and names the DOFs it holds.
            assert!(d.gap.solver_rank_min < 21, "{}: {:?}", r.label(), d.gap);
            assert_ne!(d.gap.null_dofs, 0, "{}", r.label());
        }
    }
    let in_dims: Vec<String> = s
        .doublets
        .iter()
        .filter(|d| d.static_result.rank_walking < 25 && d.static_result.rank_pose_walking == 21)
        .map(|d| d.static_result.label())
        .collect();
    assert_eq!(in_dims, ["(8 7)", "(9 6)"]);
    // Both toes of the right foot hidden: the right ankle angles (q1, q2) are the unseen ones.
    let toes = &s.doublets[0];
    assert_eq!(toes.static_result.label(), "(2 1)");
    assert_eq!(toes.gap.null_dofs & 0b11, 0b11);
}

#[test]
fn triplets_of_fig_3_5() {
    let s = bip_study::triplets::run(&quick()).expect("triplets study");
    let [first, second] = &s.triplets[..] else {
        panic!("two triplets")
    };
    // [16 2 12] alone keeps the rank (as in the report); hiding the other toe of a foot then
    // blinds that ankle: rank 23, the report's figure too.
    assert_eq!(first.alone.rank_walking, 25);
    for (r, report) in &first.with_one_more {
        if r.hidden[3] == 1 || r.hidden[3] == 11 {
            assert_eq!((r.rank_walking, *report), (23, 23), "{}", r.label());
        }
    }
    // [16 5 10] is full rank while walking but not for planar postures.
    assert_eq!(second.alone.rank_walking, 25);
    assert!(second.alone.rank_sagittal < 25);
}

#[test]
fn static_convergence_reaches_machine_precision_and_tracking_needs_few_iterations() {
    let s = bip_study::convergence::run(&quick()).expect("convergence study");
    let rows = &s.per_iteration;
    assert_eq!(rows.len(), bip_study::convergence::MAX_K);
    assert!(
        rows[0].clean_mean_l1 > 1e-3,
        "one iteration from standing cannot be exact"
    );
    assert!(
        rows[rows.len() - 1].clean_max_l1 < 1e-8,
        "{:?}",
        rows.last()
    );
    assert_eq!(s.cold_converged, s.frames);
    assert_eq!(s.warm_converged, s.warm_frames);
    assert!(s.warm_iterations_max <= 4, "{}", s.warm_iterations_max);
    assert!(s.warm_residual_max_m < 1e-9, "{}", s.warm_residual_max_m);
    // Hidden doublets leave a larger error on average than none.
    assert!(rows[rows.len() - 1].doublets_mean_l1 > rows[rows.len() - 1].clean_mean_l1);
}

#[test]
fn error_grows_with_noise_and_one_millimetre_costs_under_half_a_degree() {
    let options = StudyOptions {
        frames: 60,
        ..quick()
    };
    let s = bip_study::noise::run(&options).expect("noise study");
    let rows = &s.rows;
    assert!(rows[0].tracking_error.angle_rms_deg < 1e-6);
    for w in rows.windows(2) {
        assert!(w[1].static_error.angle_rms_deg > w[0].static_error.angle_rms_deg);
    }
    let one_mm = rows
        .iter()
        .find(|r| r.noise_std_m == 0.001)
        .expect("1 mm level");
    assert!(
        one_mm.tracking_error.angle_rms_deg <= 0.5,
        "{:?}",
        one_mm.tracking_error
    );
    assert!(
        one_mm.calibrated_dims_mm <= 2.0,
        "{}",
        one_mm.calibrated_dims_mm
    );
}

#[test]
fn outputs_are_written_as_csv_markdown_and_png() {
    let dir = std::env::temp_dir().join(format!("bip-study-{}", std::process::id()));
    let options = StudyOptions {
        out_dir: Some(dir.clone()),
        postures: 2,
        ..quick()
    };
    bip_study::tags::run(&options).expect("tags study");
    let csv = std::fs::read_to_string(dir.join("tags.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 15, "header, baseline and 13 tags");
    let md = std::fs::read_to_string(dir.join("tags.md")).expect("md");
    assert!(md.contains("| (16) |"));
    let png = std::fs::read(dir.join("tags.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
}
