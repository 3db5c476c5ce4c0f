//! The campaign of `rl2 reproduce` as a plan: a miniature reproduce (2 rounds × 2
//! episodes, 2 seeds) lists exactly the expected jobs and dependencies; its jobs run one
//! by one through the binary give the same table3 bytes as the local executor; a job
//! run again changes no file; and the errors name the file, field or job at fault.

mod campaign;

use std::fs;
use std::time::Instant;

use campaign::{copy_dir, job_ids, read_json, rl2, rl2_ok, snapshot, strings, Mini, BIN};

#[test]
fn the_plan_lists_every_job_with_its_command_result_and_dependencies() {
    let mini = Mini::new();
    let w = mini.workdir("plan");
    let args = mini.args(&[
        "--designer",
        "offline",
        "--misocp-time-limit",
        "1",
        "--mpc",
        "persistence",
        "--plan-only",
    ]);
    // A key in the environment is a job's to read there, never the plan's to keep.
    let out = std::process::Command::new(BIN)
        .current_dir(&w)
        .args(&args)
        .env("RL2_LLM_API_KEY", "sk-never-written-42")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = w.join("campaign");
    let file = dir.join("plan.json");
    let text = fs::read_to_string(&file).unwrap();
    assert!(!text.contains("sk-never-written-42"));
    assert!(!dir.join("rl2-run").exists(), "--plan-only ran something");
    let plan = read_json(&file);

    let trains = [
        "train/init-seed1",
        "train/init-seed2",
        "train/fin-seed1",
        "train/fin-seed2",
        "train/sac-lag-seed1",
        "train/sac-lag-seed2",
    ];
    let mut expected = vec!["rl2-run".to_string()];
    expected.extend(strings(&trains));
    expected.extend(strings(&["misocp", "optima", "mpc/persistence", "report"]));
    assert_eq!(job_ids(&plan), expected);
    // Every file of the campaign is named relative to its directory: the plan reads
    // the same from a clone, a copy or a moved directory.
    let rel = std::path::PathBuf::new();
    for job in plan["jobs"].as_array().unwrap() {
        let id = job["id"].as_str().unwrap();
        let (stage, deps, result): (&str, Vec<String>, _) = match id {
            "rl2-run" => ("rl2-run", vec![], rel.join("rl2-run/round-02/round.json")),
            "misocp" => ("train", vec![], rel.join("misocp/summary.json")),
            "optima" => ("train", vec![], rel.join("optima/summary.json")),
            "mpc/persistence" => ("train", vec![], rel.join("mpc/persistence/summary.json")),
            "report" => {
                let mut d = strings(&trains);
                d.extend(strings(&["misocp", "optima", "mpc/persistence"]));
                ("report", d, rel.join("results.json"))
            }
            t => (
                "train",
                strings(&["rl2-run"]),
                rel.join(t).join("seed_run.json"),
            ),
        };
        assert_eq!(job["stage"], stage, "{id}");
        assert_eq!(job["depends_on"], serde_json::json!(deps), "{id}");
        assert_eq!(job["result"], result.display().to_string(), "{id}");
        let plan_file = "plan.json";
        let campaign_dir = std::path::absolute(w.join("campaign")).unwrap();
        let bin = rl2::paper::plan::relative_to(&campaign_dir, std::path::Path::new(BIN));
        let bin = bin.display().to_string();
        let command = serde_json::json!([bin, "reproduce", "--plan", plan_file, "--job", id]);
        assert_eq!(job["command"], command, "{id}");
    }
    let fin1 = &plan["jobs"][3];
    assert_eq!(
        fin1["task"],
        serde_json::json!({"kind": "train", "row": "Fin.", "round": 2, "seed": 1})
    );
    let s = &plan["settings"];
    let case_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
    let campaign_dir = std::path::absolute(w.join("campaign")).unwrap();
    assert_eq!(
        s["case_dir"],
        rl2::paper::plan::relative_to(&campaign_dir, &case_dir)
            .display()
            .to_string()
    );
    assert_eq!(s["out_dir"], ".");
    assert!(
        !text.contains(&campaign_dir.display().to_string()),
        "{text}"
    );
    assert_eq!(
        s["preset"]["sac"]["warmup_steps"], 96,
        "the preset's contents, not its file"
    );
    assert_eq!(s["rl2_run"]["designer"], "offline");
    assert_eq!(s["misocp"]["time_limit_s"], 1.0);
    // The tables' command leaves out how the campaign runs.
    assert!(!plan["command"].as_str().unwrap().contains("--plan-only"));

    let status = rl2_ok(&w, &strings(&["reproduce", "--status", "campaign"]));
    assert!(
        status.ends_with("11 jobs: 0 done, 11 not started\n"),
        "{status}"
    );

    // Jobs out of order say what they wait for.
    let job = |id: &str| strings(&["reproduce", "--plan", "campaign/plan.json", "--job", id]);
    let err = |args: &[String]| {
        let out = rl2(&w, args);
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = err(&job("train/fin-seed1"));
    assert!(
        e.contains("rl2-run/round-02/round.json") && e.contains("`rl2-run`"),
        "{e}"
    );
    let e = err(&job("report"));
    assert!(
        e.contains("train/sac-lag-seed2/seed_run.json") && e.contains("misocp/summary.json"),
        "{e}"
    );
    let e = err(&job("train/fin-seed3"));
    assert!(
        e.contains("no job `train/fin-seed3`")
            && e.contains("train/sac-lag-seed2, misocp, optima, mpc/persistence, report"),
        "{e}"
    );

    // The MISOCP job alone (in-process first; with SCIP's 1-second limit where the
    // relaxation is not exact, no optimum, which is an outcome the report prints, not a
    // failure), then again: nothing changes.
    rl2_ok(&w, &job("misocp"));
    let summary = dir.join("misocp/summary.json");
    assert!(read_json(&summary)["status"].is_string());
    let before = snapshot(&dir);
    let again = rl2_ok(&w, &job("misocp"));
    assert!(again.contains("already done"), "{again}");
    assert_eq!(snapshot(&dir), before);

    // A plan of another version, or one cut short, is refused with the file named.
    fs::write(
        &file,
        text.replace(
            &format!("\"rl2_version\": \"{}\"", rl2::VERSION),
            "\"rl2_version\": \"0.0.1\"",
        ),
    )
    .unwrap();
    let e = err(&job("misocp"));
    assert!(
        e.contains("plan.json: field `rl2_version`") && e.contains("rl2 0.0.1"),
        "{e}"
    );
    fs::write(&file, &text[..text.len() / 2]).unwrap();
    let e = err(&strings(&["reproduce", "--status", "campaign"]));
    assert!(e.contains("campaign/plan.json"), "{e}");
}

#[test]
fn jobs_run_one_by_one_write_the_local_runs_table() {
    let mini = Mini::new();
    let local = mini.workdir("local");
    let flags = ["--designer", "offline", "--no-misocp", "--mpc", "none"];
    let t = Instant::now();
    rl2_ok(
        &local,
        &mini.args(&[&flags[..], &["--threads", "2", "--quiet"]].concat()),
    );
    eprintln!(
        "miniature campaign, local executor: {:.1} s",
        t.elapsed().as_secs_f64()
    );

    let jobs = mini.workdir("jobs");
    rl2_ok(&jobs, &mini.args(&[&flags[..], &["--plan-only"]].concat()));
    let plan = read_json(&jobs.join("campaign/plan.json"));
    let t = Instant::now();
    for id in job_ids(&plan) {
        rl2_ok(
            &jobs,
            &strings(&[
                "reproduce",
                "--plan",
                "campaign/plan.json",
                "--job",
                &id,
                "--quiet",
            ]),
        );
    }
    eprintln!("the same, job by job: {:.1} s", t.elapsed().as_secs_f64());
    for table in ["table3.csv", "table3.md"] {
        let a = fs::read(local.join("campaign").join(table)).unwrap();
        let b = fs::read(jobs.join("campaign").join(table)).unwrap();
        assert_eq!(
            String::from_utf8_lossy(&a),
            String::from_utf8_lossy(&b),
            "{table}"
        );
    }

    // A finished job run again, and a finished campaign run again, change no file.
    let dir = jobs.join("campaign");
    let before = snapshot(&dir);
    for id in ["rl2-run", "train/fin-seed1", "report"] {
        let out = rl2_ok(
            &jobs,
            &strings(&["reproduce", "--plan", "campaign/plan.json", "--job", id]),
        );
        assert!(out.contains("already done"), "{out}");
    }
    assert_eq!(snapshot(&dir), before);
    let dir = local.join("campaign");
    let before = snapshot(&dir);
    rl2_ok(
        &local,
        &mini.args(&[&flags[..], &["--threads", "2", "--quiet"]].concat()),
    );
    assert_eq!(snapshot(&dir), before);
    let status = rl2_ok(&local, &strings(&["reproduce", "--status", "campaign"]));
    assert!(status.ends_with("8 jobs: 8 done\n"), "{status}");

    // A campaign directory moved elsewhere (a fresh clone of results/paper/) is read
    // where it is: its status, and a job run from its plan, concern the copy, never the
    // directory the plan was written in.
    let moved = mini.workdir("moved").join("campaign");
    copy_dir(&local.join("campaign"), &moved);
    fs::remove_file(moved.join("train/fin-seed2/seed_run.json")).unwrap();
    let status = rl2_ok(&local, &strings(&["reproduce", "--status", "campaign"]));
    assert!(status.ends_with("8 jobs: 8 done\n"), "{status}");
    let plan = moved.join("plan.json").display().to_string();
    let status = rl2_ok(&local, &strings(&["reproduce", "--status", &plan]));
    // The report was made from the training now missing: out of date, to be made again.
    assert!(
        status.ends_with(
            "report               not started\n8 jobs: 6 done, 1 started, 1 not started\n"
        ),
        "{status}"
    );
    // A resubmission reads the plan from its file: the task's command names the plan
    // by its absolute path (a Slurm task starts in no particular directory).
    let moved_dir = moved.display().to_string();
    rl2_ok(
        &local,
        &strings(&["reproduce", "--resubmit", &moved_dir, "--dry-run"]),
    );
    let script = fs::read_to_string(moved.join("slurm/train.sbatch")).unwrap();
    let abs_plan = std::path::absolute(&plan).unwrap().display().to_string();
    assert!(
        script.contains(&format!("'--plan' '{abs_plan}' '--job'")),
        "{script}"
    );
    let before = snapshot(&local.join("campaign"));
    rl2_ok(
        &local,
        &strings(&[
            "reproduce",
            "--plan",
            &plan,
            "--job",
            "train/fin-seed2",
            "--quiet",
        ]),
    );
    assert!(moved.join("train/fin-seed2/seed_run.json").is_file());
    assert_eq!(snapshot(&local.join("campaign")), before);
}

/// `--designs` keeps only the named rows' trainings; a campaign directory holding a
/// finished training gains rows under the same preset, and refuses another preset (its
/// trainings would pass for this campaign's: a job is done when its result exists).
#[test]
fn designs_pick_the_rows_and_another_presets_trainings_are_refused() {
    let mini = Mini::new();
    let w = mini.workdir("designs");
    let plan_only = |extra: &[&str]| {
        let mut a = mini.args(&[
            "--designer",
            "offline",
            "--no-misocp",
            "--mpc",
            "none",
            "--no-sac-lag",
            "--plan-only",
        ]);
        a.extend(strings(extra));
        rl2(&w, &a)
    };
    let trains = || -> Vec<String> {
        job_ids(&read_json(&w.join("campaign/plan.json")))
            .into_iter()
            .filter(|j| j.starts_with("train/"))
            .collect()
    };
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();

    let out = plan_only(&["--designs", "fin"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(trains(), ["train/fin-seed1", "train/fin-seed2"]);
    let out = plan_only(&["--designs", "fin,final"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("--designs: unknown design `final`"),
        "{}",
        stderr(&out)
    );

    // A finished training of this preset: the campaign may gain the Init. row.
    let done = w.join("campaign/train/fin-seed1/seed_run.json");
    fs::create_dir_all(done.parent().unwrap()).unwrap();
    fs::write(&done, "{}").unwrap();
    let out = plan_only(&[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let all = [
        "train/init-seed1",
        "train/init-seed2",
        "train/fin-seed1",
        "train/fin-seed2",
    ];
    assert_eq!(trains(), all);

    // Another preset (the same file, other contents) is refused, the plan left as it was.
    let before = fs::read(w.join("campaign/plan.json")).unwrap();
    fs::write(
        mini.root.path().join("preset.json"),
        r#"{"base": "rl2-no-demos", "sac": {"warmup_steps": 97}}"#,
    )
    .unwrap();
    let out = plan_only(&[]);
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(
        e.contains("holds finished trainings of another campaign")
            && e.contains("(other preset:")
            && e.contains("preset fields: sac.warmup_steps: 96 there, 97 here")
            && e.contains("campaign/train"),
        "{e}"
    );
    assert_eq!(fs::read(w.join("campaign/plan.json")).unwrap(), before);
}
