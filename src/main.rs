//! The lolo-id command line: parse, call the library, print, choose the exit code.

mod cli {
    pub mod args;
}

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use cli::args::{
    Cli, Command, EstimateArgs, EvaluateArgs, FitArgs, ImportKind, PlanCommand, RecordArgs,
    SegmentArgs, SurveyArgs, TuneArgs,
};
use lolo_id::pipeline;
use lolo_id::record::{self, RecordOptions};
use lolo_id::report::recording::{self as report_rec, ReportData};
use lolo_id::report::tables;
use lolo_id::{evaluate, survey};

fn main() -> ExitCode {
    // Like every Unix filter: a closed pipe (`lolo-id estimate … | head`) ends the program
    // quietly instead of a panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    lolo_id::log::convert::set_msg_path(cli.msg_path.clone());
    let code = match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    };
    if std::env::var_os("LOLO_ID_TIMING").is_some() {
        if let Some(bytes) = pipeline::peak_resident_bytes() {
            eprintln!("timing: peak resident {:.1} MB", bytes as f64 / 1e6);
        }
    }
    code
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Record(args) => cmd_record(args),
        Command::Segment(args) => cmd_segment(&args),
        Command::Estimate(args) => cmd_estimate(&args),
        Command::Tune(args) => cmd_tune(&args),
        Command::Fit(args) => cmd_fit(&args),
        Command::Survey(args) => cmd_survey(&args),
        Command::Evaluate(args) => cmd_evaluate(&args),
        Command::Import {
            what:
                ImportKind::Csv {
                    file,
                    map,
                    output,
                    force,
                },
        } => {
            let summary = lolo_id::log::csv_import::import_csv(&file, &map, &output, force)?;
            print!("{}", summary.render());
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            what: PlanCommand::Export(args),
        } => {
            let exported = lolo_id::sim::plan_export::export_file(&args.request())?;
            print!("{}", exported.summary());
            Ok(ExitCode::SUCCESS)
        }
        Command::Doctor { input } => {
            let bar = spinner(format!("doctor: reading {}", list(&input.log)));
            let report = lolo_id::doctor::doctor(&input.log, input.map.as_deref());
            bar.finish_and_clear();
            print!("{}", report?.render());
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A spinner on stderr saying `what` (drawn only on a terminal), ticking until cleared.
fn spinner(what: String) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    bar.set_message(what);
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// Success, or 2: the command ran but not everything it did passed.
fn passed(all: bool) -> ExitCode {
    if all {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    }
}

/// "a, b, c": the files written.
fn list(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn cmd_segment(args: &SegmentArgs) -> anyhow::Result<ExitCode> {
    let ds = args.input.input().dataset()?;
    print_data_issues(&ds);
    let out = args.output();
    let segs = pipeline::segment_into(&ds, &out)?;
    print!("{}", tables::segments_table(&segs));
    println!("wrote {} ({} segments)", out.display(), segs.segments.len());
    Ok(ExitCode::SUCCESS)
}

fn cmd_estimate(args: &EstimateArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let recursive = args.recursive.options()?;
    let run = pipeline::estimate_log(
        &args.input.input(),
        args.segments.as_deref(),
        &args.output(),
        recursive.as_ref(),
    )?;
    print_data_issues(&run.dataset);
    print!("{}", tables::segments_table(&run.segments));
    println!();
    print!("{}", tables::models_table(&run.models));
    for w in &run.models.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(r) = &run.recursive {
        println!();
        print!("{}", tables::recursive_table(&r.trajectories));
        println!("{}", r.summary_line());
    }
    let data = ReportData {
        title: format!("lolo-id estimate {}", run.dataset.source),
        dataset: Some(&run.dataset),
        segments: Some(&run.segments),
        models: Some(&run.models),
        recursive: run.recursive.as_ref().map(|r| r.trajectories.as_slice()),
        ..Default::default()
    };
    let rrd = args
        .report
        .emit(&data, run.models_file.with_file_name("report.rrd"))?;
    println!(
        "wrote {}, {}{} in {:.2} s",
        run.models_file.display(),
        run.csv_file.display(),
        rrd.map(|p| format!(" and {}", p.display()))
            .unwrap_or_default(),
        started.elapsed().as_secs_f64()
    );
    Ok(passed(run.failed() == 0))
}

fn cmd_tune(args: &TuneArgs) -> anyhow::Result<ExitCode> {
    let dir = args.output();
    let mut run = pipeline::tune_file(&args.models, &args.design.files(), &dir)?;
    print!("{}", tables::tune_summary(&run.tuned));
    let data = ReportData {
        title: format!("lolo-id tune {}", args.models.display()),
        models: Some(&run.models),
        tuned: Some(&run.tuned),
        ..Default::default()
    };
    let rrd = args.report.emit(&data, dir.join("report.rrd"))?;
    run.written.extend(rrd);
    println!("wrote {}", list(&run.written));
    Ok(passed(run.all_accepted()))
}

fn cmd_fit(args: &FitArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let design = args.design.files().load()?;
    let dir = args.output();
    let mut run = pipeline::fit(
        &args.input.input(),
        &dir,
        &design.spec,
        design.previous.as_ref(),
    )?;
    let data = ReportData {
        title: format!("lolo-id fit {}", run.dataset.source),
        dataset: Some(&run.dataset),
        segments: Some(&run.segments),
        models: Some(&run.models),
        tuned: Some(&run.tuned),
        ..Default::default()
    };
    let rrd = args.report.emit(&data, dir.join("report.rrd"))?;
    run.written.extend(rrd);
    print!("{}", run.summary());
    println!(
        "wrote {} ({} files) in {:.2} s",
        dir.display(),
        run.written.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(passed(run.all_accepted()))
}

fn cmd_survey(args: &SurveyArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let opts = survey::SurveyOptions {
        missions: args.missions.clone(),
        map: args.map.clone(),
        spec: args.design.files().load()?.spec,
        dir: args.output(),
    };
    let bar = ProgressBar::new_spinner();
    let run = survey::run(&opts, |p| match p {
        survey::SurveyProgress::Fitting { missions, threads } => {
            bar.set_message(format!("fitting {missions} missions on {threads} cores"));
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
        }
        survey::SurveyProgress::Fitted => bar.finish_and_clear(),
    })?;
    print!("{}", run.summary());
    println!(
        "wrote {} (survey.csv, survey.md, report.rrd, one fit per mission) in {:.2} s",
        opts.dir.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(passed(run.all_fitted()))
}

fn cmd_evaluate(args: &EvaluateArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let opts = args.options()?;
    let run = evaluate::evaluate(&opts, |s| eprintln!("evaluate: {s}"))?;
    print!("{}", run.printed);
    for f in &run.files {
        lolo_id::base::write_atomic(&opts.dir.join(f.name), &f.bytes)?;
    }
    args.report
        .emit(&run.report(), opts.dir.join("report.rrd"))?;
    println!(
        "wrote {} and {} in {:.1} s",
        opts.dir.join("evaluate.csv").display(),
        opts.dir.join("results.md").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(passed(run.missed() == 0))
}

fn print_data_issues(ds: &lolo_id::ident::Dataset) {
    for i in ds.issues.iter().take(30) {
        eprintln!("data: {}: {}", i.topic, i.what);
    }
    if ds.issues.len() > 30 {
        eprintln!("data: … {} more issues", ds.issues.len() - 30);
    }
    for w in &ds.warnings {
        eprintln!("warning: {w}");
    }
}

fn cmd_record(args: RecordArgs) -> anyhow::Result<ExitCode> {
    let opts = args.options();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second Ctrl-C while finishing is ignored: the file is being closed.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let prepared = record::prepare(&opts)?;
    let total = prepared.0.plan.duration_s();
    let bar =
        ProgressBar::with_draw_target(Some(total.ceil() as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("recording {bar:40} {pos}/{len} s simulated ({eta} left)")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let summary = record::record_prepared(&opts, prepared, &stop, |t| bar.set_position(t as u64))
        .with_context(|| format!("recording {} failed", opts.output.display()))?;
    bar.finish_and_clear();
    print_recorded(&summary, &opts);
    if !summary.run.decisions.is_empty() {
        print_adaptive(&summary, &opts)?;
    }
    if summary.run.interrupted {
        eprintln!(
            "interrupted: the log holds the first {:.1} s of {:.1} s and says so in its metadata",
            summary.run.simulated_s, total
        );
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

/// The log written, the simulation's figures and the messages per topic.
fn print_recorded(summary: &record::RecordSummary, opts: &RecordOptions) {
    let w = &summary.written;
    let total_msgs: u64 = w.messages.values().sum();
    println!(
        "wrote {} ({:.2} MB): scenario {}, plan {}, gains {}, seed {}",
        w.path.display(),
        w.bytes as f64 / 1e6,
        summary.scenario,
        summary.plan,
        summary.gains,
        opts.seed
    );
    println!(
        "simulated {:.1} s in {:.2} s wall ({:.0}x real time), {} RK4 steps, {} maneuvers, {} guard trips",
        summary.run.simulated_s,
        summary.wall_s,
        summary.run.simulated_s / summary.wall_s.max(1e-9),
        summary.run.steps,
        summary.run.maneuvers_completed,
        summary.run.guard_trips
    );
    println!("{:<32} {:>9}", "topic", "messages");
    for (topic, n) in &w.messages {
        println!("{topic:<32} {n:>9}");
    }
    println!("{:<32} {:>9}", "total", total_msgs);
}

/// The adaptive controller's decisions in brief, and their report beside the log.
fn print_adaptive(summary: &record::RecordSummary, opts: &RecordOptions) -> anyhow::Result<()> {
    println!(
        "adaptive controller (/lolo_id/adaptive), redesigning to {}:",
        summary
            .adaptive_spec
            .as_deref()
            .unwrap_or("the default spec")
    );
    let lines = lolo_id::adaptive::summary(&summary.run.decisions);
    for line in &lines {
        println!("  {line}");
    }
    let rrd = opts.output.with_extension("adaptive.rrd");
    report_rec::write_adaptive(&summary.run.decisions, &lines, &rrd)
        .with_context(|| format!("writing {}", rrd.display()))?;
    println!(
        "wrote {} (the decisions, gains and estimates over time)",
        rrd.display()
    );
    Ok(())
}
