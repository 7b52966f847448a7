//! Issue 16 point 3: the uncertainty of the headline figures. The Monte
//! Carlo on the virtual swimmer's input (true points, tow-line speed at
//! 1 kHz): all σ zero gives SD 0 exactly; the SD grows with σ; the same
//! seed gives the same result; N is stated; mean velocity's SD against
//! its analytic value. Then the result as the screens show it: a run
//! folder whose results.json carries an uncertainty shows "± …" on the
//! feedback screen and in the exported figure, and the command line's
//! lines read `mean thrust 39.8 ± 0.6 N (N=20)`.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::kittest::Queryable;
use poolside::model::quality::{Quality, Verdict};
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::results::{FigureSpread, Results, Uncertainty};
use poolside::run::store::{RunMeta, RunStatus};
use poolside::sim::swimmer::Technique;
use poolside::study::BaseRun;
use poolside::study::uncertainty::{
    HEADLINE_KEYS, UncertaintySettings, headline_uncertainty, lines, spread_of,
};
use poolside::ui::app::App;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

/// The virtual swimmer's 4-kick run, solved once for every test here.
fn base() -> &'static BaseRun {
    static BASE: OnceLock<BaseRun> = OnceLock::new();
    BASE.get_or_init(|| {
        let input = poolside::bench::synthetic_solve_input_for(4, Technique::T1);
        let t0 = Instant::now();
        let b = BaseRun::solve(input).expect("the virtual swimmer solves");
        println!(
            "base solve (test profile): {:.3} s",
            t0.elapsed().as_secs_f64()
        );
        b
    })
}

fn sd(u: &Uncertainty, key: &str) -> f64 {
    u.figures[key].sd.unwrap_or_else(|| panic!("{key}: no SD"))
}

/// With every σ zero each repetition solves the base's own input, so
/// every figure's SD is 0 exactly (not merely small: the SD is taken about
/// the first value), every repetition solves, and N is stated.
#[test]
fn with_every_sigma_zero_the_sd_is_exactly_zero() {
    let s = UncertaintySettings {
        n: 3,
        ..UncertaintySettings::zero()
    };
    let u = headline_uncertainty(base(), &s);
    assert_eq!((u.n, u.solved, u.failed), (3, 3, 0), "{u:?}");
    let (base_figs, _) = base().figures();
    for k in HEADLINE_KEYS {
        let Some(f) = u.figures.get(k).filter(|f| f.n > 0) else {
            assert!(!base_figs.contains_key(k), "{k} missing from the spread");
            continue;
        };
        assert_eq!(f.n, 3, "{k}");
        assert_eq!(f.sd, Some(0.0), "{k}: {f:?}");
        assert_eq!(f.p2_5, f.p97_5, "{k}");
    }
    // The muscle figures are among them (the base solves its muscles).
    assert_eq!(u.figures["muscle_work_j"].sd, Some(0.0));
    assert_eq!(u.sources.len(), 4);
}

/// More σ, more spread: every σ tripled triples the SD in the linear
/// range; asked here only to grow by more than 1.5× (the SD of 8 draws
/// is itself uncertain by ~25 %, and 3 × 0.75 / 1.25 = 1.8 > 1.5).
/// Mean velocity depends on the tow-line speed alone: its SD is the
/// speed's scale error times the mean (the per-sample noise averages out
/// over ~1800 samples), within the 99 % band of an SD from 8 draws
/// (χ²₇: 0.38–1.68 × σ).
#[test]
fn the_sd_grows_with_sigma_and_mean_velocity_matches_its_analytic_sd() {
    let t0 = Instant::now();
    let s = UncertaintySettings {
        n: 8,
        ..Default::default()
    };
    let u1 = headline_uncertainty(base(), &s);
    let per_solve = t0.elapsed().as_secs_f64() / 8.0;
    let u3 = headline_uncertainty(base(), &s.scaled(3.0));
    println!(
        "8 repetitions in {:.2} s ({per_solve:.3} s a solve over the pool, test profile)",
        u1.seconds
    );
    assert_eq!((u1.solved, u3.solved), (8, 8), "{u1:?}");
    for k in [
        "mean_thrust_n",
        "work_out_j",
        "strouhal",
        "mean_velocity_m_s",
    ] {
        let (a, b) = (sd(&u1, k), sd(&u3, k));
        println!("{k}: SD {a:.5} (σ×1), {b:.5} (σ×3)");
        assert!(a > 0.0 && b > 1.5 * a, "{k}: {a} → {b}");
    }
    let v = base().figures().0["mean_velocity_m_s"];
    let expected = v * s.velocity_scale_rel;
    let got = sd(&u1, "mean_velocity_m_s");
    println!("mean velocity SD {got:.5} m/s, analytic {expected:.5} m/s");
    assert!(
        got > 0.38 * expected && got < 1.68 * expected,
        "{got} vs {expected}"
    );
}

/// The same seed gives the same figures bit for bit (repetitions draw
/// from their own seeds, whatever thread solves them); another seed other
/// figures.
#[test]
fn the_result_is_reproducible_from_its_seed() {
    let s = UncertaintySettings {
        n: 3,
        ..Default::default()
    };
    let a = headline_uncertainty(base(), &s);
    let b = headline_uncertainty(
        base(),
        &UncertaintySettings {
            threads: Some(1),
            ..s.clone()
        },
    );
    assert_eq!(a.figures, b.figures);
    let c = headline_uncertainty(base(), &UncertaintySettings { seed: 17, ..s });
    assert_ne!(a.figures["mean_thrust_n"], c.figures["mean_thrust_n"]);
}

/// The statistics against hand-computed values: 1..=5 has mean 3, SD
/// √2.5, 2.5 % quantile 1 + 0.025 × 4 × 1 = 1.1.
#[test]
fn spread_statistics_match_hand_computed_values() {
    let f = spread_of(vec![5.0, 1.0, 3.0, 2.0, 4.0, f64::NAN]);
    assert_eq!(f.n, 5);
    assert!((f.mean.unwrap() - 3.0).abs() < 1e-12);
    assert!((f.sd.unwrap() - 2.5f64.sqrt()).abs() < 1e-12);
    assert!((f.p2_5.unwrap() - 1.1).abs() < 1e-12);
    assert!((f.p97_5.unwrap() - 4.9).abs() < 1e-12);
    assert_eq!(spread_of(vec![7.0]).sd, None);
}

/// A results record with a thrust of 39.8 N ± 0.6 N over 20 repetitions
/// and a valid verdict.
fn results_with_uncertainty() -> Results {
    let mut u = Uncertainty {
        n: 20,
        solved: 20,
        seed: 16,
        ..Default::default()
    };
    let spread = |sd: f64| FigureSpread {
        n: 20,
        sd: Some(sd),
        ..Default::default()
    };
    u.figures.insert("mean_thrust_n".into(), spread(0.6));
    u.figures.insert("strouhal".into(), spread(0.004));
    u.figures
        .insert("propulsive_efficiency".into(), spread(0.012));
    Results {
        valid: true,
        mean_thrust_n: Some(39.8),
        strouhal: Some(0.95),
        propulsive_efficiency: Some(0.2),
        quality: Quality::from_checks(Vec::new()),
        uncertainty: Some(u),
        ..Default::default()
    }
}

/// The command line's lines, and the record's round trip; an old file
/// (no uncertainty) reads as before and writes no `uncertainty` key.
#[test]
fn lines_read_value_plus_minus_sd_with_n() {
    let r = results_with_uncertainty();
    assert_eq!(r.verdict(), Verdict::Valid);
    let l = lines(&r);
    println!("{}", l.join("\n"));
    assert!(
        l.contains(&"mean thrust 39.8 ± 0.6 N (N=20)".to_string()),
        "{l:?}"
    );
    // An SD below the figure's decimals keeps one significant digit, and
    // the value is written to the same digit.
    assert!(
        l.contains(&"Strouhal number 0.950 ± 0.004 (N=20)".to_string()),
        "{l:?}"
    );
    assert!(
        l.contains(&"propulsive efficiency η_P 20.0 ± 1.2 % (N=20)".to_string()),
        "{l:?}"
    );
    let back = Results::from_slice(r.to_json_pretty().as_bytes(), "x").unwrap();
    assert_eq!(back, r);
    let old = Results::from_slice(br#"{"mean_thrust_n": 41.5}"#, "old").unwrap();
    assert_eq!(old.uncertainty, None);
    assert!(!old.to_json_pretty().contains("uncertainty"));
    assert!(lines(&old).is_empty());
}

/// A run folder with signals (as tests/ui_layout.rs makes them) and the
/// results above.
fn run_with_results(root: &Path) -> PathBuf {
    let dir = root.join("2026-01-01_s").join("R-unc");
    std::fs::create_dir_all(&dir).unwrap();
    let sig = ui_helpers::swim_signals(1.8, 0.0, Some(1.0));
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    RunMeta {
        run_id: "R-unc".into(),
        number: 1,
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        description: "uncertainty".into(),
        status: RunStatus::Complete,
        created_wall: "2026-01-01T10:00:01Z".into(),
        duration_s: 12.0,
        ..Default::default()
    }
    .save(&dir)
    .unwrap();
    results_with_uncertainty().write(&dir).unwrap();
    dir
}

/// The feedback screen's headline figures read "39.8 ± 0.6 N"; the
/// exported figure (PNG, SVG, PDF) lists the same text.
#[test]
fn the_feedback_screen_and_the_export_show_the_plus_minus() {
    let root = common::scratch("unc-ui");
    let dir = run_with_results(&root);
    let mut app = App::new(
        &egui::Context::default(),
        ui_helpers::test_settings(&root),
        false,
    );
    app.open_in_feedback(dir.clone());
    let mut h = ui_helpers::harness(app);
    ui_helpers::wait(&mut h, "the results", 10.0, |a| {
        a.feedback.run.is_some() && !a.feedback.results.stored.is_empty()
    });
    for _ in 0..4 {
        h.step();
    }
    assert!(h.query_by_label("39.8 ± 0.6 N").is_some(), "no ± label");
    assert!(h.query_by_label("20.0 ± 1.2 %").is_some());
    // A figure without a spread stays as it was.
    assert!(h.query_all_by_label_contains("±").count() >= 3);
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    let fig = poolside::ui::export::FeedbackFigure::of(&run, 101.0, None);
    let texts: Vec<&str> = fig.results.iter().map(|(_, t, _)| t.as_str()).collect();
    assert!(texts.contains(&"39.8 ± 0.6 N"), "{texts:?}");
    let out = root.join("export");
    std::fs::create_dir_all(&out).unwrap();
    let files = fig.export(&out).unwrap();
    let svg = files
        .iter()
        .find(|p| p.extension().is_some_and(|x| x == "svg"))
        .unwrap();
    let text = std::fs::read_to_string(svg).unwrap();
    assert!(text.contains("39.8 ± 0.6 N"), "the SVG lacks the ± figure");
    let csv = poolside::ui::export::results_csv(&results_with_uncertainty());
    assert!(csv.lines().next().unwrap().ends_with(",sd,n"), "{csv}");
    assert!(csv.contains(",0.6,20"), "{csv}");
}

/// A job announced finished before its follow-up work (the uncertainty)
/// gives `Finished` first and `Updated` at its end, nothing else after
/// the announcement (its progress is not sent: the screens show results).
#[test]
fn an_announced_job_is_finished_first_and_updated_at_its_end() {
    use poolside::solve_run::queue::{Job, JobContext, JobOutcome, SolverEvent, SolverQueue};
    let q = SolverQueue::new(
        1,
        4,
        std::sync::Arc::new(|job: &Job, ctx: &JobContext| {
            let results = job.run_dir.join("results.json");
            ctx.announce("solved".into(), results.clone());
            ctx.progress(0.5, "uncertainty");
            std::thread::sleep(std::time::Duration::from_millis(50));
            Ok(JobOutcome::Done {
                summary: "solved".into(),
                results,
            })
        }),
    );
    let id = q
        .submit("/runs/a".into(), None, serde_json::json!({}))
        .unwrap();
    let mut ev = Vec::new();
    while !matches!(ev.last(), Some(SolverEvent::Updated { .. })) {
        ev.push(
            q.events()
                .recv_timeout(std::time::Duration::from_secs(10))
                .expect("an event"),
        );
    }
    assert_eq!(
        ev,
        vec![
            SolverEvent::Started { job: id },
            SolverEvent::Finished {
                job: id,
                summary: "solved".into(),
                results: "/runs/a/results.json".into()
            },
            SolverEvent::Updated {
                job: id,
                results: "/runs/a/results.json".into()
            },
        ]
    );
    q.shutdown();
}

/// A study of five evaluations, each output its index; the summary says
/// how many it got.
struct Tiny;

impl poolside::study::Study for Tiny {
    fn kind(&self) -> &'static str {
        "tiny"
    }
    fn settings_json(&self) -> serde_json::Value {
        serde_json::json!({})
    }
    fn budget(&self) -> Option<usize> {
        Some(5)
    }
    fn plan(&self, done: &[poolside::study::Evaluation]) -> poolside::study::Plan {
        if done.len() >= 5 {
            return poolside::study::Plan::Finished;
        }
        poolside::study::Plan::Evaluate(
            (0..5)
                .map(|i| poolside::study::Task {
                    index: i,
                    ..Default::default()
                })
                .collect(),
        )
    }
    fn evaluate(&self, task: &poolside::study::Task) -> poolside::study::Evaluation {
        std::thread::sleep(std::time::Duration::from_millis(20));
        poolside::study::Evaluation {
            index: task.index,
            outputs: [("x".to_string(), task.index as f64)].into(),
            ..Default::default()
        }
    }
    fn summarise(
        &self,
        done: &[poolside::study::Evaluation],
        dir: &Path,
    ) -> Result<String, poolside::study::StudyError> {
        let sum: f64 = done.iter().map(|e| e.outputs["x"]).sum();
        // A table as the real studies write them, to see it drawn as one.
        let text = format!(
            "# Tiny study\n\n| case | T\u{304} [N] |\n|---|---|\n| **sum of x** | {sum} |\n\ntiny: {} evaluations, sum {sum}",
            done.len()
        );
        std::fs::write(dir.join("summary.md"), &text).unwrap();
        Ok(text)
    }
}

/// The Studies tab renders its kinds, Start runs a study in the
/// background, its progress reaches 5 of 5 and the summary (sum 0+…+4 =
/// 10) is shown, its table as a grid.
#[test]
fn the_studies_tab_starts_a_study_and_shows_its_summary() {
    use poolside::ui::studies::StudyKind;
    let root = common::scratch("unc-studies");
    let mut app = App::new(
        &egui::Context::default(),
        ui_helpers::test_settings(&root),
        false,
    );
    app.studies.kinds.push(StudyKind {
        name: "tiny".into(),
        about: "five evaluations".into(),
        default_flags: String::new(),
        make: std::sync::Arc::new(|_: &poolside::ui::studies::StudyRequest| {
            Ok(Box::new(Tiny) as Box<dyn poolside::study::Study>)
        }),
    });
    app.studies.pick = app.studies.kinds.len() - 1;
    app.studies.out_dir = root.join("tiny-study").display().to_string();
    app.tab = poolside::ui::app::Tab::Studies;
    let mut h = ui_helpers::harness(app);
    h.step();
    assert!(h.query_by_label("uncertainty").is_some());
    assert!(h.query_by_label("sweep").is_some());
    ui_helpers::click(&mut h, "Start");
    ui_helpers::wait(&mut h, "the study", 20.0, |a| a.studies.outcome.is_some());
    let p = h.state().studies.progress.clone().expect("progress");
    assert_eq!((p.done, p.budget), (5, Some(5)));
    let summary = h.state().studies.outcome.clone().unwrap().unwrap();
    assert!(
        summary.ends_with("tiny: 5 evaluations, sum 10"),
        "{summary}"
    );
    assert!(h.query_by_label("tiny: 5 evaluations, sum 10").is_some());
    // The summary's markdown drawn: a heading, the table as a grid with
    // its cells (bold marks gone, T̄ spelled out for the font), no pipes.
    assert!(h.query_by_label("Tiny study").is_some());
    assert!(h.query_by_label("mean T [N]").is_some());
    assert!(h.query_by_label("sum of x").is_some());
    assert_eq!(h.query_all_by_label_contains("|").count(), 0);
    assert!(root.join("tiny-study").join("summary.md").exists());
    // The runner's folder: one file per evaluation and the table.
    assert!(root.join("tiny-study").join("evaluations.csv").exists());
    assert!(root.join("tiny-study").join("study.json").exists());
}

/// A wrong option of a real kind is named under the field as typed and
/// Start stays disabled; the defaults of every kind parse.
#[test]
fn the_studies_tab_checks_a_kinds_options_as_typed() {
    let root = common::scratch("unc-studies-flags");
    let mut app = App::new(
        &egui::Context::default(),
        ui_helpers::test_settings(&root),
        false,
    );
    app.tab = poolside::ui::app::Tab::Studies;
    app.studies.pick = app
        .studies
        .kinds
        .iter()
        .position(|k| k.name == "montecarlo")
        .unwrap();
    app.studies
        .flags
        .insert("montecarlo".into(), "--repetitions many".into());
    let mut h = ui_helpers::harness(app);
    h.step();
    let shown = h
        .query_all_by_label_contains("options: invalid value 'many'")
        .count();
    assert_eq!(shown, 1, "the option's error is shown");
    h.get_by_label("Start").click();
    h.run();
    assert!(h.state().studies.running.is_none(), "Start is disabled");
    h.state_mut()
        .studies
        .flags
        .insert("montecarlo".into(), "--repetitions 5".into());
    h.run();
    assert_eq!(
        h.query_all_by_label_contains("options:").count(),
        0,
        "the error goes when the option is fixed"
    );
    assert!(
        h.query_by_label_contains("poolside study montecarlo --run RUN_DIR")
            .is_some(),
        "the command line is shown"
    );
}
