//! The divers' photographs of a coloured photogrammetry model, rendered at
//! known poses and exported as Metashape cameras in the model's own frame:
//! the input `seafuse colour` needs, for the demo survey or for measuring
//! how colouring scales with the number and size of photographs.
//!
//! ```text
//! cargo run --release -p seafuse-sim --example diver_photos -- \
//!     demo/photogrammetry.ply demo/model_to_utm.txt divers [--stops-m 2.5] [--width 1024]
//! ```
//! writes `divers/photos/DIVE_nnnn.png` and `divers/cameras.xml`.

use clap::Parser;
use seafuse_core::cloud;
use seafuse_core::colour::camera::grid_rotation;
use seafuse_sim::photos::divers::{DiverPlan, write_photographs};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(about = "Render divers' photographs of a coloured model")]
struct Args {
    /// The coloured model (PLY or LAS), in its own frame.
    model: PathBuf,
    /// The model's placement on the grid (4 × 4, as `seafuse export`
    /// takes it): only its scale is used, to size the dive in metres.
    model_to_utm: PathBuf,
    /// Output directory.
    out: PathBuf,
    /// Distance between the divers' stops, metres.
    #[arg(long, default_value_t = 2.5)]
    stops_m: f64,
    /// Image width in pixels; the height and focal length keep the
    /// default lens's proportions (1024 × 768, 70° across).
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(64..=12_000))]
    width: u32,
    /// Splat size of each model point, metres.
    #[arg(long, default_value_t = 0.02)]
    splat_m: f64,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("diver_photos: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let model = cloud::read_cloud(&args.model)?;
    let colours = model.colours.ok_or_else(|| format!("{}: no colours", args.model.display()))?;
    let text = std::fs::read_to_string(&args.model_to_utm)?;
    // As `seafuse export` reads it (the CLI's reader is out of the
    // simulator's reach): 16 numbers, row by row.
    let values: Vec<f64> = text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
    if values.len() != 16 {
        let file = args.model_to_utm.display();
        return Err(
            format!("{file}: {} numbers, not the 16 of a 4 × 4 matrix", values.len()).into()
        );
    }
    let m: [[f64; 4]; 4] = std::array::from_fn(|i| {
        std::array::from_fn(|j| values.get(i * 4 + j).copied().unwrap_or(f64::NAN))
    });
    let (metres_per_unit, _) = grid_rotation(&m).ok_or_else(|| {
        format!("{}: not a rotation, a grid scale and an offset", args.model_to_utm.display())
    })?;
    let per_metre = 1.0 / metres_per_unit;
    let mut plan = DiverPlan::for_scale(per_metre);
    plan.spacing = args.stops_m * per_metre;
    let zoom = f64::from(args.width) / f64::from(plan.lens.width);
    let lens = &mut plan.lens;
    lens.width = args.width;
    lens.height = (f64::from(lens.height) * zoom).round() as u32;
    for v in [&mut lens.fx, &mut lens.fy, &mut lens.cx, &mut lens.cy] {
        *v *= zoom;
    }
    let t0 = std::time::Instant::now();
    let cameras =
        write_photographs(&args.out, &model.positions, &colours, &plan, args.splat_m * per_metre)?;
    eprintln!(
        "{}: {} photographs of {} × {} in {:.1} s",
        args.out.display(),
        cameras.len(),
        plan.lens.width,
        plan.lens.height,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
