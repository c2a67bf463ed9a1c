//! The `catapult` command line: run, series, fidelity override, example, bad cases.

use std::process::Command;

fn catapult() -> Command {
    Command::new(env!("CARGO_BIN_EXE_catapult"))
}

/// The result JSON a successful run printed (its stderr in the failure message).
fn result_of(out: std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn reference_path() -> String {
    format!("{}/examples/reference.json", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn run_prints_the_result_and_writes_the_series() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("series.csv");
    let out = catapult()
        .args(["run", &reference_path(), "--series"])
        .arg(&csv)
        .output()
        .unwrap();
    let result = result_of(out);
    assert_eq!(result["fidelity"], "lumped");
    assert_eq!(result["feasible"], false);
    let exit = result["metrics"]["uav_exit_speed"].as_f64().unwrap();
    assert!((exit - 48.51).abs() < 0.5, "{exit}");
    assert!(result["constraints"]["impact_speed"]["ok"] == false);
    assert_eq!(result["stats"]["cell_updates"], 0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with(
        "t,x,v,a_cart_g,p_drive,p_cushion,p_receiver,f_supply,f_rv1,f_rv2,T_drive,T_cushion"
    ));
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > 1000);
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]), "time increases");
    // The series' pressures start at the documented initial state.
    assert!((rows[0][4] - 101_325.0).abs() < 1e-6 && (rows[0][6] - 1e6).abs() < 1e-3);
}

#[test]
fn example_prints_a_valid_case() {
    let out = catapult().arg("example").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let case = catapult::case::Case::from_json(&text).unwrap();
    assert_eq!(case.control.braking_length, 0.72);
}

#[test]
fn fidelity_flag_overrides_the_case() {
    let out = catapult()
        .args(["run", &reference_path(), "--fidelity", "lumped"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let out = catapult()
        .args(["run", &reference_path(), "--fidelity", "sideways"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("sideways"));
}

/// `--fidelity lumped` on a case written for the axisymmetric model: the run is the
/// lumped run of the same case, as the library computes it from the document with
/// `solver.fidelity` set to `lumped`, and as the CLI runs that document.
#[test]
fn fidelity_lumped_runs_an_axisymmetric_case_as_the_lumped_model() {
    let axisym = format!(
        "{}/examples/damper-issue-14.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&axisym).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(doc["solver"]["fidelity"], "axisymmetric");
    let out = catapult()
        .args(["run", &axisym, "--fidelity", "lumped"])
        .output()
        .unwrap();
    let mut overridden = result_of(out);
    assert_eq!(overridden["fidelity"], "lumped");
    assert_eq!(overridden["stats"]["cell_updates"], 0);

    // The same case with the fidelity written into the document.
    doc["solver"]["fidelity"] = serde_json::json!("lumped");
    let dir = tempfile::tempdir().unwrap();
    let lumped = dir.path().join("lumped.json");
    std::fs::write(&lumped, doc.to_string()).unwrap();
    let mut written = result_of(catapult().arg("run").arg(&lumped).output().unwrap());
    let case = catapult::case::Case::from_json(&doc.to_string()).unwrap();
    let library = catapult::solver::run(&case, &Default::default()).unwrap();
    let mut library = serde_json::to_value(&library.result).unwrap();
    // Everything but the wall time: hash, metrics, constraints, events, steps.
    for result in [&mut overridden, &mut written, &mut library] {
        result["stats"]
            .as_object_mut()
            .unwrap()
            .remove("wall_time_s")
            .unwrap();
    }
    assert_eq!(overridden, written);
    assert_eq!(overridden, library);
    assert!(overridden["metrics"]["uav_exit_speed"].as_f64().unwrap() > 0.0);
}

#[test]
fn bad_case_exits_non_zero_naming_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    let mut doc: serde_json::Value =
        serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).unwrap();
    doc["valves"]["rv1"]["diameter"] = serde_json::json!(-0.03);
    doc["mechanics"]["tackle_efficiency"] = serde_json::json!(1.5);
    std::fs::write(&path, doc.to_string()).unwrap();
    let out = catapult().arg("run").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("valves.rv1.diameter"), "{err}");
    assert!(err.contains("mechanics.tackle_efficiency"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "nothing on stdout for a rejected case"
    );

    std::fs::write(&path, "{ not json").unwrap();
    let out = catapult().arg("run").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("malformed JSON"));
}

/// The result JSON without its wall time (the one field two runs of a case may differ in).
fn without_wall_time(mut result: serde_json::Value) -> serde_json::Value {
    result["stats"]
        .as_object_mut()
        .expect("stats")
        .remove("wall_time_s");
    result
}

/// `catapult run A B C`: the cases in one process, one JSON line each in the order given,
/// each result the one a process of its own prints; a bad case is its own line naming
/// its fields, the others still run, and the exit status says a case was invalid.
#[test]
fn several_cases_run_in_one_process_as_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    let mut doc: serde_json::Value =
        serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).unwrap();
    doc["valves"]["rv1"]["diameter"] = serde_json::json!(-0.03);
    std::fs::write(&bad, doc.to_string()).unwrap();
    let damper = format!(
        "{}/examples/damper-issue-14.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let files = [reference_path(), bad.display().to_string(), damper.clone()];
    let out = catapult()
        .arg("run")
        .args(&files)
        .args(["--fidelity", "lumped", "--threads", "2"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "a case was invalid");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("3 cases: 1 invalid, 0 failed"), "{stderr}");
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (line, file) in lines.iter().zip(&files) {
        assert_eq!(line["file"], file.as_str());
    }
    let error = lines[1]["error"].as_str().unwrap();
    assert!(error.contains("valves.rv1.diameter"), "{error}");
    assert!(lines[1].get("result").is_none());
    for (line, file) in [(&lines[0], &files[0]), (&lines[2], &damper)] {
        assert!(line.get("error").is_none(), "{line}");
        let alone = catapult()
            .args(["run", file, "--fidelity", "lumped"])
            .output()
            .unwrap();
        assert_eq!(
            without_wall_time(line["result"].clone()),
            without_wall_time(result_of(alone)),
            "{file}"
        );
    }
    assert_eq!(lines[0]["result"]["fidelity"], "lumped");
    assert_eq!(lines[2]["result"]["fidelity"], "lumped");

    // The flags of one run's files take one case.
    let out = catapult()
        .args(["run", &files[0], &files[2], "--series"])
        .arg(dir.path().join("s.csv"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--series takes one case"));
    assert!(out.stdout.is_empty());

    // A file that cannot be read is its line, with the reason; the exit status is 1, as
    // for one such file.
    let missing = dir.path().join("missing.json");
    let out = catapult()
        .arg("run")
        .arg(&files[0])
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("2 cases: 0 invalid, 1 failed"), "{stderr}");
    let text = String::from_utf8(out.stdout).unwrap();
    let last: serde_json::Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    let error = last["error"].as_str().unwrap();
    assert!(error.contains("No such file"), "{error}");
}

/// `converge --max-run-seconds` is each grid's wall-clock budget: 0 is refused naming the
/// flag, and a budget shorter than the coarsest grid's run stops the study naming it.
#[test]
fn converge_takes_a_run_budget() {
    let case = reference_path();
    let out = catapult()
        .args(["converge", &case, "--max-run-seconds", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-run-seconds"));
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("study.json");
    let out = catapult()
        .args(["converge", &case, "--max-run-seconds", "0.05", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("max_wall_seconds") && stderr.contains("0.05"),
        "{stderr}"
    );
    assert!(!json.exists(), "no study written");
}
