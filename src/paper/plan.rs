//! The campaign as data: `DIR/plan.json` lists every job of a reproduction (the RL2
//! run, one training per picked design and seed, the MISOCP, the report) with its
//! command line, its output directory, the file that marks it done and the jobs it
//! waits for. Every executor (local threads, Slurm) runs this same plan, and every job
//! runs from the plan alone, so a node needs nothing but the binary and the plan.
//!
//! ```text
//! stage rl2-run   rl2-run                                   (absent with --from)
//! stage train     train/<row>-seed<N> ← rl2-run; misocp     (misocp absent with --no-misocp)
//!                 optima; mpc/<forecast>                     (the comparators, --mpc)
//! stage report    report ← every train job, misocp and the comparators
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::llm::ChatSettings;
use crate::refine::persist::{read_json, write_json, RunDir};
use crate::refine::RefineError;
use crate::sac::{LagrangianConfig, Preset};

use super::jobs::SEED_RUN_FILE;

/// The plan's file name in the campaign directory.
pub const PLAN_FILE: &str = "plan.json";
/// The MISOCP job's result: the summary the report reads.
pub const MISOCP_SUMMARY: &str = "summary.json";
/// The report job's result (written after the tables and figures).
pub const RESULTS_FILE: &str = "results.json";

pub const STAGE_RL2_RUN: &str = "rl2-run";
pub const STAGE_TRAIN: &str = "train";
pub const STAGE_REPORT: &str = "report";
/// The row name of the SAC-Lagrangian trainings.
pub const SAC_LAG_ROW: &str = "SAC-Lag";

/// A whole campaign.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The rl2 that wrote the plan; another version refuses it (its jobs' results could
    /// differ from the ones already on disk).
    pub rl2_version: String,
    /// The reproduce command as the user typed it, without the flags that only choose
    /// how it runs (executor, threads, progress): the tables print it, so a local and a
    /// Slurm run of the same campaign write the same bytes.
    pub command: String,
    pub settings: CampaignSettings,
    pub jobs: Vec<PlannedJob>,
}

/// What every job of the campaign is run with (paths absolute).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSettings {
    pub case_dir: PathBuf,
    pub out_dir: PathBuf,
    /// The RL2 run whose rounds give the designs (`out_dir/rl2-run` when the campaign
    /// makes it, the `--from` directory otherwise).
    pub run_dir: PathBuf,
    pub seeds: u64,
    pub episodes: usize,
    /// The training preset itself, not a file name: a node may not have the file.
    pub preset: Preset,
    /// The SAC-Lag row's constraint (`None`: no such row).
    pub sac_lag: Option<LagrangianConfig>,
    /// `None`: no MISOCP job (`--no-misocp`).
    pub misocp: Option<MisocpSettings>,
    /// `None`: the run exists already (`--from`).
    pub rl2_run: Option<Rl2RunSettings>,
    /// What an operator would run instead, and the optimum of every validation day
    /// (absent from plans written before these rows existed: none of them).
    #[serde(default)]
    pub comparators: ComparatorSettings,
    /// The rows of the RL2 run's designs that are trained (`Init.`, `Mid.`, `Fin.`;
    /// `None`: every row [`picked_rounds`] picks). `--designs fin` trains the final
    /// design alone, and a later campaign with every row takes its trainings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub designs: Option<Vec<String>>,
}

/// The rows `--designs` may name.
pub const DESIGN_ROWS: [&str; 3] = ["Init.", "Mid.", "Fin."];

/// The comparator rows of the campaign.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparatorSettings {
    /// One MPC job per forecast (`persistence`, `profile`, …).
    pub mpc_forecasts: Vec<String>,
    /// The MPC's steps modelled one by one (see `mpc::MpcConfig::fine_steps`; `None`:
    /// every step on its own).
    pub mpc_fine_steps: Option<usize>,
    /// The in-process optimum of every validation day.
    pub validation_optima: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MisocpSettings {
    pub time_limit_s: f64,
}

/// The RL2 run the campaign makes.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rl2RunSettings {
    pub rounds: usize,
    /// `offline`, `openai` or `replay:FILE`, resolved when the plan was written so that
    /// a node with another environment makes the same choice.
    pub designer: String,
    pub run_seed: u64,
    /// The model endpoint's settings; never the API key, which each job reads from its
    /// environment.
    /// The non-secret chat settings (`rl2 run --llm-*`).
    pub llm: ChatSettings,
    /// The command line recorded in the run's run.json.
    pub argv: Vec<String>,
}

/// One job of the plan.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedJob {
    /// `rl2-run`, `train/<row>-seed<N>`, `misocp`, `report`.
    pub id: String,
    pub stage: String,
    /// What runs it, alone: `<rl2> reproduce --plan <plan.json> --job <id>`.
    pub command: Vec<String>,
    pub out_dir: PathBuf,
    /// The job is done when this file exists (its last write).
    pub result: PathBuf,
    pub depends_on: Vec<String>,
    pub task: Task,
}

/// What a job does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Task {
    Rl2Run,
    /// One seed of one row (`Init.`, `Mid.`, `Fin.`, `SAC-Lag`) on its round's design.
    Train {
        row: String,
        round: usize,
        seed: u64,
    },
    Misocp,
    /// The in-process optimum of every validation day.
    Optima,
    /// The MPC with one forecast on the test day and every validation day.
    Mpc {
        forecast: String,
    },
    Report,
}

impl PlannedJob {
    pub fn is_done(&self) -> bool {
        self.result.is_file()
    }
}

/// How much newer than the report another job's result must be to make it out of date.
const REPORT_CLOCK_SLACK: std::time::Duration = std::time::Duration::from_secs(5);

impl Plan {
    /// `job` is done: its result exists and, for the report, no other job's result is
    /// missing or newer than it (that job ran in another process, `--job` by hand or a
    /// Slurm task, or its result was replaced: the tables no longer show it).
    pub fn job_is_done(&self, job: &PlannedJob) -> bool {
        job.is_done() && (job.task != Task::Report || !self.report_is_stale(job))
    }

    fn report_is_stale(&self, report: &PlannedJob) -> bool {
        let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        let Some(made) = modified(&report.result) else {
            return true;
        };
        // A fresh clone or a copy writes the files out in no particular order within a
        // second or two; a job redone takes far longer than that after its report.
        let made = made + REPORT_CLOCK_SLACK;
        self.jobs
            .iter()
            .filter(|j| j.task != Task::Report)
            .any(|j| modified(&j.result).is_none_or(|t| t > made))
    }
}

/// The rows of Table III for a run of `n` rounds: `(row, round)`, rounds from 1; the
/// first, the middle and the last round (fewer rows when the run has fewer than three).
pub fn picked_rounds(n: usize) -> Vec<(&'static str, usize)> {
    match n {
        0 => Vec::new(),
        1 => vec![("Fin.", 1)],
        2 => vec![("Init.", 1), ("Fin.", 2)],
        n => vec![("Init.", 1), ("Mid.", (n - 1) / 2 + 1), ("Fin.", n)],
    }
}

/// The directory name of a row's trainings: `init`, `mid`, `fin`, `sac-lag`.
pub fn row_tag(row: &str) -> String {
    row.trim_end_matches('.').to_lowercase()
}

impl Plan {
    /// The plan of `settings`; `rounds` is the number of rounds of the RL2 run (planned,
    /// or found in the `--from` run), `binary` the rl2 every job's command runs.
    pub fn new(command: String, settings: CampaignSettings, rounds: usize, binary: &Path) -> Plan {
        let plan_path = settings.out_dir.join(PLAN_FILE);
        let job = |id: String, stage: &str, out_dir: PathBuf, result: PathBuf, deps, task| {
            let command = vec![
                binary.display().to_string(),
                "reproduce".into(),
                "--plan".into(),
                plan_path.display().to_string(),
                "--job".into(),
                id.clone(),
            ];
            PlannedJob {
                id,
                stage: stage.into(),
                command,
                out_dir,
                result,
                depends_on: deps,
                task,
            }
        };
        let out = &settings.out_dir;
        let mut jobs = Vec::new();
        let mut after_run = Vec::new();
        if settings.rl2_run.is_some() {
            let run = RunDir::new(&settings.run_dir);
            jobs.push(job(
                "rl2-run".into(),
                STAGE_RL2_RUN,
                settings.run_dir.clone(),
                run.round_record(rounds),
                Vec::new(),
                Task::Rl2Run,
            ));
            after_run.push("rl2-run".to_string());
        }
        let mut rows = picked_rounds(rounds);
        if let Some(keep) = &settings.designs {
            rows.retain(|(row, _)| keep.iter().any(|k| k == row));
        }
        if settings.sac_lag.is_some() && rounds > 0 {
            rows.push((SAC_LAG_ROW, rounds));
        }
        let mut report_deps = Vec::new();
        for (row, round) in rows {
            for seed in 1..=settings.seeds {
                let name = format!("{}-seed{seed}", row_tag(row));
                let dir = out.join("train").join(&name);
                let id = format!("train/{name}");
                report_deps.push(id.clone());
                let task = Task::Train {
                    row: row.into(),
                    round,
                    seed,
                };
                let result = dir.join(SEED_RUN_FILE);
                jobs.push(job(id, STAGE_TRAIN, dir, result, after_run.clone(), task));
            }
        }
        if settings.misocp.is_some() {
            let dir = out.join("misocp");
            let result = dir.join(MISOCP_SUMMARY);
            jobs.push(job(
                "misocp".into(),
                STAGE_TRAIN,
                dir,
                result,
                Vec::new(),
                Task::Misocp,
            ));
            report_deps.push("misocp".into());
        }
        let cmp = &settings.comparators;
        if cmp.validation_optima {
            let dir = out.join("optima");
            let result = dir.join(MISOCP_SUMMARY);
            jobs.push(job(
                "optima".into(),
                STAGE_TRAIN,
                dir,
                result,
                Vec::new(),
                Task::Optima,
            ));
            report_deps.push("optima".into());
        }
        for forecast in &cmp.mpc_forecasts {
            let id = format!("mpc/{forecast}");
            let dir = out.join("mpc").join(forecast.replace(':', "-"));
            let result = dir.join(MISOCP_SUMMARY);
            let task = Task::Mpc {
                forecast: forecast.clone(),
            };
            jobs.push(job(id.clone(), STAGE_TRAIN, dir, result, Vec::new(), task));
            report_deps.push(id);
        }
        jobs.push(job(
            "report".into(),
            STAGE_REPORT,
            out.clone(),
            out.join(RESULTS_FILE),
            report_deps,
            Task::Report,
        ));
        Plan {
            rl2_version: crate::VERSION.to_string(),
            command,
            settings,
            jobs,
        }
    }

    pub fn path(&self) -> PathBuf {
        self.settings.out_dir.join(PLAN_FILE)
    }

    /// Writes `out_dir/plan.json` atomically; the same plan found there is left as it
    /// is, so running a finished campaign again changes no file. Paths are written
    /// relative to the campaign directory (the case and a `--from` run as `../…`), so a
    /// campaign copied, cloned or moved reads where it is.
    pub fn write(&self) -> Result<PathBuf, RefineError> {
        let path = self.path();
        self.refuse_other_trainings()?;
        let portable = self.portable();
        let same = std::fs::read_to_string(&path)
            .ok()
            .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
            .zip(serde_json::to_value(&portable).ok())
            .is_some_and(|(old, new)| old == new);
        if !same {
            write_json(&path, &portable)?;
        }
        Ok(path)
    }

    /// A training job is done when its result file exists, so a campaign directory that
    /// holds finished trainings of another preset, episode count, scenario or RL2 run
    /// would pass them off as this campaign's: refused, naming what differs.
    fn refuse_other_trainings(&self) -> Result<(), RefineError> {
        let Ok(old) = Plan::read(&self.path()) else {
            return Ok(());
        };
        let trained = old
            .jobs
            .iter()
            .any(|j| matches!(j.task, Task::Train { .. }) && j.is_done());
        let (a, b) = (&old.settings, &self.settings);
        let differs = [
            (a.preset != b.preset, "preset"),
            (a.episodes != b.episodes, "episode count"),
            // A campaign without the SAC-Lag row has no SAC-Lag trainings to mistake.
            (
                a.sac_lag.is_some() && b.sac_lag.is_some() && a.sac_lag != b.sac_lag,
                "SAC-Lag budget",
            ),
            (a.case_dir != b.case_dir, "scenario"),
            (a.run_dir != b.run_dir, "RL2 run"),
        ];
        let what: Vec<&str> = differs.iter().filter(|d| d.0).map(|d| d.1).collect();
        if !trained || what.is_empty() {
            return Ok(());
        }
        // Two presets of one name differ in a field: name it, or the message reads as if
        // nothing differed.
        let fields = match (
            serde_json::to_value(&a.preset),
            serde_json::to_value(&b.preset),
        ) {
            (Ok(x), Ok(y)) => super::field_diff::summary(&x, &y)
                .map(|d| format!("; preset fields: {d}"))
                .unwrap_or_default(),
            _ => String::new(),
        };
        Err(RefineError::Campaign(format!(
            "{} holds finished trainings of another campaign (other {}: preset `{}`, {} \
             episodes there; preset `{}`, {} episodes here{fields}), which this one would \
             take as its own: give another --out, or move {} away",
            self.settings.out_dir.display(),
            what.join(", "),
            a.preset.name,
            a.episodes,
            b.preset.name,
            b.episodes,
            self.settings.out_dir.join("train").display()
        )))
    }

    /// The plan with its paths relative to `out_dir`, the binary of the commands
    /// included (read back, they are absolute again: see [`Plan::read`]).
    fn portable(&self) -> Plan {
        let base = self.settings.out_dir.clone();
        let rel = |p: &Path| relative_to(&base, p);
        let mut plan = self.clone();
        let st = &mut plan.settings;
        st.case_dir = rel(&st.case_dir);
        st.run_dir = rel(&st.run_dir);
        st.out_dir = PathBuf::from(".");
        for job in &mut plan.jobs {
            job.out_dir = rel(&job.out_dir);
            job.result = rel(&job.result);
            for (k, arg) in job.command.iter_mut().enumerate() {
                let p = Path::new(arg.as_str());
                if p.is_absolute() && (k == 0 || p.starts_with(&base)) {
                    *arg = rel(p).display().to_string();
                }
            }
        }
        plan
    }

    /// The plan read from `here` with its relative paths made absolute again.
    fn resolve(&mut self, here: &Path) {
        let abs = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                normalize(&here.join(p))
            }
        };
        let st = &mut self.settings;
        st.case_dir = abs(&st.case_dir);
        st.run_dir = abs(&st.run_dir);
        st.out_dir = abs(&st.out_dir);
        for job in &mut self.jobs {
            job.out_dir = abs(&job.out_dir);
            job.result = abs(&job.result);
            // The binary when written as a path (a bare name is looked up on PATH),
            // and the argument of --plan always: `plan.json` alone is relative too.
            let mut after_plan = false;
            for (k, arg) in job.command.iter_mut().enumerate() {
                if after_plan || (k == 0 && arg.contains('/')) {
                    *arg = abs(Path::new(arg.as_str())).display().to_string();
                }
                after_plan = arg == "--plan";
            }
        }
    }

    /// Reads a plan, refusing one of another rl2 version. `path` is the plan file or the
    /// campaign directory that holds it.
    pub fn read(path: &Path) -> Result<Plan, RefineError> {
        let file = if path.is_dir() {
            path.join(PLAN_FILE)
        } else {
            path.to_path_buf()
        };
        if !file.is_file() {
            return Err(RefineError::Campaign(format!(
                "{} is not a campaign plan (no such file); write one with `rl2 reproduce \
                 --plan-only --out DIR` (or run `rl2 reproduce`, which writes it)",
                file.display()
            )));
        }
        let mut plan: Plan = read_json(&file)?;
        if plan.settings.out_dir.is_relative() {
            let here = file.parent().unwrap_or(Path::new("."));
            let here = std::path::absolute(here).unwrap_or_else(|_| here.to_path_buf());
            plan.resolve(&here);
        }
        if plan.rl2_version != crate::VERSION {
            return Err(RefineError::Campaign(format!(
                "{}: field `rl2_version`: the plan was written by rl2 {}, this is rl2 {}; run \
                 its jobs with the rl2 that wrote it, or write the plan again with this one \
                 (the same `rl2 reproduce` command with --plan-only)",
                file.display(),
                plan.rl2_version,
                crate::VERSION
            )));
        }
        if let Some(here) = file.parent().and_then(|d| std::fs::canonicalize(d).ok()) {
            let recorded = std::fs::canonicalize(&plan.settings.out_dir).ok();
            if recorded.as_deref() != Some(here.as_path()) {
                plan.relocate(&here);
            }
        }
        Ok(plan)
    }

    /// Moves every path under the recorded `out_dir` to `here`, the directory the plan
    /// was read from: a campaign directory moved or cloned elsewhere (results/paper/ in a
    /// fresh clone) is read where it is, never where it was written. Paths outside it
    /// (the case directory, the binary, a `--from` run) are left as recorded.
    fn relocate(&mut self, here: &Path) {
        let old = self.settings.out_dir.clone();
        let moved = |p: &Path| match p.strip_prefix(&old) {
            Ok(rest) => here.join(rest),
            Err(_) => p.to_path_buf(),
        };
        self.settings.run_dir = moved(&self.settings.run_dir);
        for job in &mut self.jobs {
            job.out_dir = moved(&job.out_dir);
            job.result = moved(&job.result);
            for arg in &mut job.command {
                let p = Path::new(arg.as_str());
                if p.starts_with(&old) {
                    *arg = moved(p).display().to_string();
                }
            }
        }
        self.settings.out_dir = here.to_path_buf();
    }

    /// The stages in the order they run.
    pub fn stages(&self) -> Vec<&str> {
        let mut stages: Vec<&str> = Vec::new();
        for j in &self.jobs {
            if !stages.contains(&j.stage.as_str()) {
                stages.push(&j.stage);
            }
        }
        stages
    }

    pub fn stage_jobs<'a>(&'a self, stage: &'a str) -> impl Iterator<Item = &'a PlannedJob> {
        self.jobs.iter().filter(move |j| j.stage == stage)
    }

    /// The job named `id`, or an error listing the ids the plan has.
    pub fn job(&self, id: &str) -> Result<&PlannedJob, RefineError> {
        self.jobs.iter().find(|j| j.id == id).ok_or_else(|| {
            let ids: Vec<&str> = self.jobs.iter().map(|j| j.id.as_str()).collect();
            RefineError::Campaign(format!(
                "{}: no job `{id}`; its jobs are: {}",
                self.path().display(),
                ids.join(", ")
            ))
        })
    }
}

/// `path` relative to the directory `base` (both absolute): `base/a/b` → `a/b`, a
/// sibling of `base` → `../x`; a path on another root stays absolute.
pub fn relative_to(base: &Path, path: &Path) -> PathBuf {
    let (base, path) = (normalize(base), normalize(path));
    if path == base {
        return PathBuf::from(".");
    }
    let b: Vec<_> = base.components().collect();
    let p: Vec<_> = path.components().collect();
    let common = b.iter().zip(&p).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return path;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// `a/./b/../c` → `a/c`, without touching the file system.
fn normalize(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// The command as it goes into the plan and the tables: `argv` without the flags that
/// only choose how the campaign runs, so that every executor prints the same command.
pub fn campaign_command(argv: &[String]) -> String {
    const WITH_VALUE: [&str; 6] = [
        "--executor",
        "--slurm-partition",
        "--slurm-max-parallel",
        "--slurm-time",
        "--threads",
        "--plan",
    ];
    const ALONE: [&str; 3] = ["--plan-only", "--dry-run", "--quiet"];
    let mut kept = vec!["rl2".to_string()];
    let mut args = argv.iter().skip(1);
    while let Some(a) = args.next() {
        let flag = a.split('=').next().unwrap_or(a);
        if ALONE.contains(&a.as_str()) {
            continue;
        }
        if WITH_VALUE.contains(&flag) {
            if !a.contains('=') {
                args.next();
            }
            continue;
        }
        kept.push(if a.contains(' ') {
            format!("{a:?}")
        } else {
            a.clone()
        });
    }
    kept.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_relative_to_the_campaign_and_back() {
        let base = Path::new("/w/results/paper/ieee33");
        assert_eq!(relative_to(base, base), PathBuf::from("."));
        assert_eq!(
            relative_to(base, Path::new("/w/results/paper/ieee33/train/fin-seed1")),
            PathBuf::from("train/fin-seed1")
        );
        assert_eq!(
            relative_to(base, Path::new("/w/cases/ieee33")),
            PathBuf::from("../../../cases/ieee33")
        );
        assert_eq!(
            normalize(&base.join("../../../cases/ieee33")),
            PathBuf::from("/w/cases/ieee33")
        );
    }

    #[test]
    fn rows_follow_the_number_of_rounds() {
        assert_eq!(picked_rounds(1), vec![("Fin.", 1)]);
        assert_eq!(picked_rounds(2), vec![("Init.", 1), ("Fin.", 2)]);
        assert_eq!(
            picked_rounds(5),
            vec![("Init.", 1), ("Mid.", 3), ("Fin.", 5)]
        );
        assert_eq!(
            picked_rounds(4),
            vec![("Init.", 1), ("Mid.", 2), ("Fin.", 4)]
        );
        assert_eq!(row_tag("SAC-Lag"), "sac-lag");
        assert_eq!(row_tag("Fin."), "fin");
    }

    #[test]
    fn the_command_leaves_out_how_it_runs() {
        let argv: Vec<String> = [
            "/x/rl2",
            "reproduce",
            "--seeds",
            "2",
            "--executor",
            "slurm",
            "--slurm-max-parallel=1",
            "--dry-run",
            "--threads",
            "2",
            "--out",
            "a b",
        ]
        .map(String::from)
        .to_vec();
        assert_eq!(
            campaign_command(&argv),
            r#"rl2 reproduce --seeds 2 --out "a b""#
        );
    }
}
