//! The `astroplate` command: argument parsing, the progress display and exit codes only.

use std::path::PathBuf;
use std::process::ExitCode;

use astroplate::pipeline::outdir::OutputMode;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "astroplate",
    version,
    about = "Precise star positions from runs of CCD frames: detection, least-squares centering \
             (gauss, wgauss, moffat, epsf), Gaia cross-match, plate models and the precision premium.",
    after_help = "Examples:\n  astroplate run pipelines/demo.toml\n  astroplate run my-night.toml --out out/night1 --threads 2\n  astroplate run my-night.toml --resume      # finish an interrupted run\n  astroplate run my-night.toml --force       # replace an earlier run's products\n  astroplate run my-night.toml --shard 2/3 --out part2   # a third of the frames\n  astroplate merge part1 part2 part3 --out night       # the run's products of the shards\n  astroplate check my-night.toml\n  astroplate simulate pipelines/demo.toml --out sim/\n  astroplate compare out/m35 out/ngc1664 --out out/compare\n  astroplate advise frames/*.fits --out advice.csv\n  astroplate run pipelines/paper/flux-std-set1.toml --quick"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the pipeline that FILE describes.
    Run {
        file: PathBuf,
        /// Output folder; overrides [output] dir.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads for per-frame work (default and most: the machine's cores). Outputs do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        /// The output folder holds an earlier run's products: remove them first.
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// The output folder holds an unfinished run of the same pipeline: keep its finished
        /// frames and redo the rest (the products are those of an uninterrupted run).
        #[arg(long)]
        resume: bool,
        /// Run an `experiment` stage at its quick scale (a quarter of the frames per level,
        /// every third level, a quarter of the phases): the findings in seconds instead of minutes.
        #[arg(long)]
        quick: bool,
        /// Reduce only the K-th of N equal blocks of the frames, writing only their per-frame
        /// products; `astroplate merge` then makes the run's products of the N folders.
        #[arg(long, value_name = "K/N")]
        shard: Option<astroplate::pipeline::shard::Shard>,
    },
    /// Validate FILE (keys, types, ranges, paths, stage order) and read its catalogue and
    /// centroid tables without running; print every stage with its resolved parameters and units.
    Check { file: PathBuf },
    /// Write the synthetic frames, truth table and catalogue that FILE's `simulate` stage describes.
    Simulate {
        file: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        /// The output folder holds an earlier run's products: remove them first.
        #[arg(long)]
        force: bool,
    },
    /// Combine the folders of a run's shards (`run --shard K/N`) into the run's products, as the
    /// unsharded run would have written them.
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder; default the pipeline's [output] dir.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        threads: Option<usize>,
        /// The output folder holds an earlier run's products: remove them first.
        #[arg(long)]
        force: bool,
    },
    /// Measure each FRAME, predict every centering method's error for its own stars, and say
    /// which to use and what the others would lose (docs/advise.md).
    Advise {
        #[arg(required = true)]
        frames: Vec<PathBuf>,
        /// Take `[instrument]` and the `detect` and `center` stages' settings from this
        /// pipeline file (default: the defaults).
        #[arg(long)]
        pipeline: Option<PathBuf>,
        /// Also write the advice as CSV, one row per frame.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Overlay the precision-premium curves of several finished runs in one table and one plot.
    Compare {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn mode(force: bool, resume: bool) -> OutputMode {
    match (force, resume) {
        (true, _) => OutputMode::Force,
        (_, true) => OutputMode::Resume,
        _ => OutputMode::Fresh,
    }
}

/// SIGINT or SIGTERM: the run finishes the frames in progress and stops, keeping them; a second
/// one stops at once (the finished frames are kept either way).
fn on_signal() {
    let asked = std::sync::atomic::AtomicBool::new(false);
    let installed = ctrlc::set_handler(move || {
        use astroplate::pipeline::{interrupt, outdir};
        if asked.swap(true, std::sync::atomic::Ordering::SeqCst) || !interrupt::in_frame_pass() {
            // No destructor runs on this exit: the lock goes by hand. Finished products are
            // whole (written under temporary names and renamed).
            outdir::release_all();
            eprintln!("astroplate: interrupted");
            std::process::exit(130);
        }
        eprintln!(
            "astroplate: interrupted: finishing the frames in progress (again to stop at once)"
        );
        astroplate::pipeline::interrupt::request();
    });
    if let Err(e) = installed {
        eprintln!("astroplate: warning: no signal handler ({e}): an interrupt stops at once");
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    on_signal();
    let result = match cli.command {
        Command::Run {
            file,
            out,
            threads,
            force,
            resume,
            quick,
            shard,
        } => {
            astroplate::pipeline::cli::run(&file, out, threads, mode(force, resume), (quick, shard))
        }
        Command::Merge {
            dirs,
            out,
            threads,
            force,
        } => astroplate::pipeline::cli::merge(&dirs, out, threads, mode(force, false)),
        Command::Check { file } => astroplate::pipeline::cli::check(&file),
        Command::Simulate { file, out, force } => {
            astroplate::pipeline::cli::simulate(&file, out, mode(force, false))
        }
        Command::Compare { dirs, out } => astroplate::pipeline::cli::compare(&dirs, out),
        Command::Advise {
            frames,
            pipeline,
            out,
        } => astroplate::pipeline::advise::run(&frames, pipeline.as_deref(), out.as_deref())
            .map(|t| print!("{t}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("astroplate: {}", astroplate::pipeline::error::one_line(&e));
            match e {
                astroplate::pipeline::PipelineError::Interrupted { .. } => ExitCode::from(130),
                _ => ExitCode::FAILURE,
            }
        }
    }
}
