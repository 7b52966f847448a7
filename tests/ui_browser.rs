//! The runs browser (issue 15, point 10), headless: the results columns
//! (verdict, mean velocity, thrust, η_P, kick frequency) from each run's
//! results.json; a click on a header sorts the rows (again: the other
//! way); the search and the verdict filter narrow them; choosing an
//! athlete shows their runs across two sessions in date order on the trend.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use poolside::model::quality::{Check, Quality, Verdict};
use poolside::run::results::Results;
use poolside::run::store::{RunMeta, RunStatus, RunSummary};
use poolside::ui::app::{App, Tab};
use poolside::ui::settings::Settings;
use poolside::ui::trends::Headline;
use std::path::Path;
use ui_helpers::{harness, wait};

struct Run {
    session: &'static str,
    athlete: &'static str,
    number: u32,
    /// Minutes after 10:00 on the session's day.
    minute: u32,
    description: &'static str,
    velocity: f64,
    /// The solve's mean thrust and whether its checks passed.
    thrust: Option<(f64, Verdict)>,
}

const RUNS: [Run; 5] = [
    Run {
        session: "2026-01-01_a",
        athlete: "A1",
        number: 2,
        minute: 20,
        description: "T2 dolphin easy",
        velocity: 1.81,
        thrust: Some((48.5, Verdict::Valid)),
    },
    Run {
        session: "2026-01-01_a",
        athlete: "A1",
        number: 1,
        minute: 5,
        description: "T1 flutter",
        velocity: 1.72,
        thrust: Some((41.25, Verdict::Valid)),
    },
    Run {
        session: "2026-01-01_a",
        athlete: "B2",
        number: 3,
        minute: 30,
        description: "T2 dolphin max",
        velocity: 1.95,
        thrust: Some((62.75, Verdict::Invalid)),
    },
    Run {
        session: "2026-01-08_b",
        athlete: "A1",
        number: 1,
        minute: 0,
        description: "T2 dolphin race",
        velocity: 1.88,
        thrust: Some((53.0, Verdict::Valid)),
    },
    Run {
        session: "2026-01-08_b",
        athlete: "B2",
        number: 2,
        minute: 10,
        description: "glide",
        velocity: 1.60,
        thrust: None,
    },
];

fn run_id(r: &Run) -> String {
    format!(
        "2026-January-{}_Athlete_{}_{:03}",
        &r.session[8..10],
        r.athlete,
        r.number
    )
}

/// The run folders (run.json and, where solved, results.json).
fn write_runs(root: &Path) {
    for r in &RUNS {
        let dir = root.join(r.session).join(run_id(r));
        std::fs::create_dir_all(&dir).unwrap();
        RunMeta {
            run_id: run_id(r),
            number: r.number,
            athlete_id: r.athlete.into(),
            session: r.session.into(),
            description: r.description.into(),
            status: RunStatus::Complete,
            created_wall: format!("{}T10:{:02}:00Z", &r.session[..10], r.minute),
            duration_s: 10.0,
            summary: RunSummary {
                mean_velocity_m_s: Some(r.velocity),
                distance_m: Some(10.0 * r.velocity),
                ..Default::default()
            },
            ..Default::default()
        }
        .save(&dir)
        .unwrap();
        if let Some((t, v)) = r.thrust {
            let checks = match v {
                Verdict::Valid => Vec::new(),
                v => vec![Check {
                    name: "test".into(),
                    description: "set by the test".into(),
                    outcome: v,
                    ..Default::default()
                }],
            };
            let res = Results {
                mean_thrust_n: Some(t),
                propulsive_efficiency: Some(0.3),
                kick_frequency_hz: Some(2.1),
                quality: Quality::from_checks(checks),
                ..Default::default()
            };
            std::fs::write(dir.join("results.json"), res.to_json_pretty()).unwrap();
        }
    }
}

fn browser(root: &Path) -> Harness<'static, App> {
    let settings = Settings {
        data_root: root.to_path_buf(),
        athlete_id: "T1".into(),
        ..Default::default()
    };
    let mut app = App::new(&egui::Context::default(), settings, false);
    app.tab = Tab::Browser;
    let mut h = harness(app);
    wait(&mut h, "the run list", 10.0, |a| {
        a.browser.entries.len() == RUNS.len()
    });
    h.run_steps(2);
    h
}

/// The listed runs, top to bottom (by their description's row on
/// screen: each run's is its own).
fn listed(h: &Harness<'static, App>) -> Vec<String> {
    let mut v: Vec<(f32, String)> = RUNS
        .iter()
        .filter_map(|r| {
            let y = h.query_by_label(r.description)?.rect().center().y;
            Some((y, run_id(r)))
        })
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.into_iter().map(|x| x.1).collect()
}

/// The runs' names in the order of `key` (ascending).
fn ids_by<K: PartialOrd>(key: impl Fn(&Run) -> K, keep: impl Fn(&Run) -> bool) -> Vec<String> {
    let mut v: Vec<&Run> = RUNS.iter().filter(|r| keep(r)).collect();
    v.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
    v.into_iter().map(run_id).collect()
}

#[test]
fn results_columns_and_a_click_on_a_header_sorts() {
    let root = common::scratch("ui-browser-sort");
    write_runs(&root);
    let mut h = browser(&root);
    for c in [
        "verdict",
        "mean v (m/s)",
        "thrust (N)",
        "η_P (%)",
        "kick f (Hz)",
    ] {
        // The headers are buttons (a click sorts).
        let header = h.query_by_role_and_label(egui::accesskit::Role::Button, c);
        assert!(header.is_some(), "no column {c}");
    }
    // The figures as the runs' files give them; B2's invalid thrust not.
    for t in ["48.5", "41.2", "53.0", "1.81"] {
        assert!(h.query_by_label(t).is_some(), "no cell {t}");
    }
    // η_P and kick frequency of the three valid solves; B2's invalid one
    // shows neither.
    assert_eq!(h.query_all_by_label("30.0").count(), 3);
    assert_eq!(h.query_all_by_label("2.10").count(), 3);
    assert_eq!(h.query_all_by_label("invalid").count(), 1);
    assert_eq!(h.query_all_by_label("not solved").count(), 1);
    assert!(
        h.query_by_label("62.8").is_none(),
        "an invalid thrust shown"
    );
    // Newest first to begin with.
    let by_date = |r: &Run| format!("{}{:02}", r.session, r.minute);
    let mut newest = ids_by(by_date, |_| true);
    newest.reverse();
    assert_eq!(listed(&h), newest);
    // Mean thrust, ascending; the runs without one (unsolved, invalid) last.
    h.get_by_label("thrust (N)").click();
    h.run_steps(2);
    let thrust = |r: &Run| match r.thrust {
        Some((t, Verdict::Valid)) => t,
        _ => f64::INFINITY,
    };
    let up = listed(&h);
    assert_eq!(up[..3], ids_by(thrust, |r| thrust(r).is_finite())[..]);
    assert_eq!(up.len(), RUNS.len());
    // Again: descending.
    h.get_by_label("thrust (N)").click();
    h.run_steps(2);
    let mut down = ids_by(thrust, |r| thrust(r).is_finite());
    down.reverse();
    assert_eq!(listed(&h)[..3], down[..]);
    // Mean velocity, ascending.
    h.get_by_label("mean v (m/s)").click();
    h.run_steps(2);
    assert_eq!(listed(&h), ids_by(|r| r.velocity, |_| true));
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_search_and_the_verdict_filter_narrow_the_rows() {
    let root = common::scratch("ui-browser-filter");
    write_runs(&root);
    let mut h = browser(&root);
    assert_eq!(listed(&h).len(), RUNS.len());
    h.get_by_label("search").click();
    h.run_steps(1);
    h.get_by_label("search").type_text("DOLPHIN");
    h.run_steps(3);
    let dolphins = ids_by(|r| r.velocity, |r| r.description.contains("dolphin"));
    let mut shown = listed(&h);
    shown.sort();
    let mut want = dolphins.clone();
    want.sort();
    assert_eq!(shown, want, "the search keeps the dolphin-kick runs");
    assert!(h.query_by_label_contains("3 of 5 runs").is_some());
    // Only the valid ones among them.
    h.state_mut().browser.filter.verdict = poolside::ui::browser::VerdictFilter::Is(Verdict::Valid);
    h.run_steps(2);
    let mut shown = listed(&h);
    shown.sort();
    let mut want = ids_by(
        |r| r.velocity,
        |r| r.description.contains("dolphin") && matches!(r.thrust, Some((_, Verdict::Valid))),
    );
    want.sort();
    assert_eq!(shown, want);
    h.get_by_label("Clear filters").click();
    h.run_steps(2);
    assert_eq!(listed(&h).len(), RUNS.len());
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_trend_shows_an_athletes_runs_across_sessions_in_date_order() {
    let root = common::scratch("ui-browser-trend");
    write_runs(&root);
    let mut h = browser(&root);
    assert!(h.query_by_label_contains("Trend of").is_none());
    // Choose the athlete in the filter's list.
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "athlete")
        .click();
    h.run_steps(2);
    // The list's entry (a button; the table's cells are labels).
    h.get_by_role_and_label(egui::accesskit::Role::Button, "A1")
        .click();
    h.run_steps(3);
    assert_eq!(h.state().browser.filter.athlete, "A1");
    assert!(h.query_by_label("Trend of A1").is_some());
    // A1's runs: two in the first session (run 1 at 10:05, run 2 at
    // 10:20), one a week later; listed under the plot in date order.
    let lines = [
        "2026-01-01 · 2026-01-01_a · run 1: 1.72 m/s",
        "2026-01-01 · 2026-01-01_a · run 2: 1.81 m/s",
        "2026-01-08 · 2026-01-08_b · run 1: 1.88 m/s",
    ];
    let ys: Vec<f32> = lines
        .iter()
        .map(|l| {
            h.query_by_label(l)
                .unwrap_or_else(|| panic!("no trend line {l}"))
                .rect()
                .center()
                .y
        })
        .collect();
    assert!(
        ys.windows(2).all(|w| w[0] < w[1]),
        "not in date order: {ys:?}"
    );
    assert!(
        h.query_by_label_contains("run 3: 1.95").is_none(),
        "B2's run"
    );
    // The plotted series is the same, and on the thrust the same order.
    h.state_mut().browser.trend = Headline::MeanThrust;
    h.run_steps(2);
    for l in [
        "2026-01-01 · 2026-01-01_a · run 1: 41.2 N",
        "2026-01-01 · 2026-01-01_a · run 2: 48.5 N",
        "2026-01-08 · 2026-01-08_b · run 1: 53.0 N",
    ] {
        assert!(h.query_by_label(l).is_some(), "no trend line {l}");
    }
    let s = poolside::ui::trends::series(&h.state().browser.entries, "A1", Headline::MeanThrust);
    assert_eq!(
        s.iter().map(|p| (p.x, p.value)).collect::<Vec<_>>(),
        [(1.0, 41.25), (2.0, 48.5), (3.0, 53.0)]
    );
    assert_eq!(poolside::ui::trends::session_starts(&s).len(), 2);
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}
