//! `catapult optimise STUDY.json`: the real binary, its stdout, stderr and exit code.

use std::process::Command;

fn catapult() -> Command {
    Command::new(env!("CARGO_BIN_EXE_catapult"))
}

/// Run the binary with `args`: it must succeed and print JSON on stdout.
fn json_of(args: &[&str]) -> serde_json::Value {
    let out = catapult().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn example_with(edit: impl FnOnce(&mut serde_json::Value)) -> tempfile::NamedTempFile {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/study-sweep.json");
    let mut study: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut study);
    let file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(file.path(), serde_json::to_vec(&study).unwrap()).unwrap();
    file
}

#[test]
fn a_batch_sweep_prints_the_study_result_on_stdout() {
    let file = example_with(|s| s["samples"] = serde_json::json!(12));
    let out = catapult()
        .args(["optimise", file.path().to_str().unwrap()])
        .args(["--max-evaluations", "12"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(result["evaluations"].as_array().unwrap().len(), 12);
    assert!(result["message"]
        .as_str()
        .unwrap()
        .contains("12 evaluations"));
    // Either a best design with the full case, or the closest one.
    let best = &result["best"];
    if best.is_null() {
        assert!(result["closest"]["variables"].is_array());
    } else {
        assert!(best["case"]["cylinder"]["bore"].is_number());
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("12/12"), "progress bar on stderr: {stderr}");
}

#[test]
fn a_bad_study_names_its_fields_and_exits_2() {
    let file = example_with(|s| {
        s["variables"][1]["upper"] = serde_json::json!(0.001);
        s["case"]["cylinder"]["bore"] = serde_json::json!(-1.0);
    });
    let out = catapult()
        .args(["optimise", file.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("variables[1].upper"), "{stderr}");
    assert!(stderr.contains("case.cylinder.bore"), "{stderr}");
}

#[test]
fn max_evaluations_on_the_command_line_is_checked_too() {
    let file = example_with(|_| {});
    let out = catapult()
        .args(["optimise", file.path().to_str().unwrap()])
        .args(["--max-evaluations", "10"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("samples"));
}

/// The issue's demonstration through the real binary: `catapult optimise` on an example
/// study prints the best design's full case (`best.case`); `catapult run` on that case
/// alone says it is feasible.
fn the_best_case_of_an_example_study_is_feasible_when_run(method: &str) {
    let study = format!(
        "{}/examples/study-{method}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let result = json_of(&["optimise", &study]);
    assert!(result["evaluations"].as_array().unwrap().len() <= 300);
    let best = &result["best"];
    assert!(
        best.is_object(),
        "{method}: no best design: {}",
        result["message"]
    );
    let case = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(case.path(), serde_json::to_vec(&best["case"]).unwrap()).unwrap();

    let run = json_of(&["run", case.path().to_str().unwrap()]);
    assert_eq!(run["feasible"], true, "{}", run["constraints"]);
    let impact = run["metrics"]["impact_speed"].as_f64().unwrap();
    let bounce = run["metrics"]["bounce_back"].as_f64().unwrap();
    assert!(impact <= 1.1, "impact {impact}");
    assert!(bounce <= 0.005, "bounce back {bounce}");
    assert_eq!(run["case_hash"], best["evaluation"]["case_hash"]);
    assert_eq!(run["metrics"], best["evaluation"]["metrics"]);
    eprintln!(
        "{method}: {} (evaluation {}) → catapult run: feasible, exit {}, impact {impact}, bounce {bounce}",
        best["evaluation"]["variables"],
        best["evaluation"]["index"],
        run["metrics"]["uav_exit_speed"]
    );
}

#[test]
fn the_gradient_example_ends_with_a_design_that_runs_feasible() {
    the_best_case_of_an_example_study_is_feasible_when_run("gradient");
}

#[test]
fn the_nelder_mead_example_ends_with_a_design_that_runs_feasible() {
    the_best_case_of_an_example_study_is_feasible_when_run("nelder-mead");
}

#[test]
fn run_with_robustness_checks_every_scenario_or_names_the_bad_field() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/reference.json");
    let block = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(
        block.path(),
        r#"{"parameters": [{"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165}],
            "scenarios": {"lhs": 2, "seed": 4}}"#,
    )
    .unwrap();
    let check = json_of(&["run", case, "--robustness", block.path().to_str().unwrap()]);
    let scenarios = check["scenarios"].as_array().unwrap();
    // The nominal point, both corners, two Latin-hypercube points.
    assert_eq!(scenarios.len(), 5);
    let delays: Vec<f64> = scenarios
        .iter()
        .map(|s| s["values"][0].as_f64().unwrap())
        .collect();
    assert_eq!(&delays[..3], &[0.015, 0.0135, 0.0165]);
    // The reference design breaks the impact limit (7.3 m/s nominal): infeasible, and the
    // impact's worst case is the largest impact of the five.
    assert_eq!(check["feasible"], false);
    let worst = scenarios
        .iter()
        .map(|s| s["metrics"]["impact_speed"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    let impact = &check["margins"][0];
    assert_eq!(impact["metric"], "impact_speed");
    assert_eq!(impact["worst"].as_f64(), Some(worst));
    assert!((impact["margin"].as_f64().unwrap() - (1.1 - worst) / 1.1).abs() < 1e-12);

    std::fs::write(
        block.path(),
        r#"{"parameters": [{"path": "valves.rv2.delay", "lower": 0.0165, "upper": 0.0135}]}"#,
    )
    .unwrap();
    let out = catapult()
        .args(["run", case, "--robustness", block.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("robustness.parameters[0].upper"),
        "{stderr}"
    );
}

/// `bench-problems --rtol-scale`: every trial runs at each multiplier (a column of the
/// table), the gate's summary counts the trials per multiplier; without the option the
/// table is as before; a multiplier ≤ 0 is refused naming the option.
#[test]
fn bench_problems_runs_each_trial_at_each_rtol_multiplier() {
    let dir = tempfile::tempdir().unwrap();
    let problems = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/problems");
    for suffix in ["json", "reference.json"] {
        std::fs::copy(
            format!("{problems}/uav55-3var.{suffix}"),
            dir.path().join(format!("tiny.{suffix}")),
        )
        .unwrap();
    }
    let bench = |extra: &[&str]| {
        catapult()
            .args(["bench-problems", dir.path().to_str().unwrap()])
            .args(["--seeds", "0", "--methods", "nelder-mead"])
            .args(["--max-evaluations", "6", "--threads", "1"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = bench(&["--rtol-scale", "0.5,2"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Six designs find nothing within 1 % of the reference: the trials miss (exit 1).
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("| problem | method | seed | rtol × |"),
        "{stdout}"
    );
    let rows: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("| tiny | nelder-mead | 0 |"))
        .collect();
    assert_eq!(rows.len(), 2, "{stdout}");
    assert!(rows[0].contains("| 0 | 0.5 |") && rows[1].contains("| 0 | 2 |"));
    assert!(
        rows.iter().all(|r| r.ends_with("/ 6 | **no** |")),
        "{rows:?}"
    );
    assert!(
        stdout.contains("| problem | method | rtol × 0.5 | rtol × 2 | all | worst ratio |"),
        "{stdout}"
    );
    let summary = stdout
        .lines()
        .find(|l| l.starts_with("| tiny | nelder-mead | 0 of 1 |"))
        .unwrap_or_else(|| panic!("summary row in {stdout}"));
    assert!(
        summary.contains("| 0 of 1 | 0 of 1 | 0 of 2 |"),
        "{summary}"
    );
    // Neither trial's six designs holds a feasible one (45 in 20 000 samples of the box).
    assert!(
        summary.ends_with("| 0 of 2 | –, 2 none feasible |"),
        "{summary}"
    );
    assert!(stdout.contains("| all | all | 0 of 1 | 0 of 1 | 0 of 2 |"));
    assert!(stderr.contains("seed 0 rtol ×0.5:"), "{stderr}");

    let out = bench(&[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.starts_with("| problem | method | seed | reference | best |"),
        "{stdout}"
    );
    assert!(!stdout.contains("rtol"), "{stdout}");
    assert_eq!(stdout.lines().count(), 3, "{stdout}");

    let out = bench(&["--rtol-scale", "1,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rtol-scale"));
}
