//! The thesis's five experiments: CSV, SVG plots and (with `--json`) a summary on stdout.
//!
//! `cargo run --release -p springlock-sim --example experiments -- <basic|conservation|
//! rotation|determinism|destruction|all> [--out DIR] [--integrator symplectic|explicit] [--json]`

use clap::{Parser, ValueEnum};
use plotters::prelude::*;
use serde_json::json;
use springlock_sim::experiments::{self, Integrator, TABLE_TIMES};
use springlock_sim::{Fixed, Scalar, World};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Which {
    Basic,
    Conservation,
    Rotation,
    Determinism,
    Destruction,
    All,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Method {
    Symplectic,
    Explicit,
}

#[derive(Parser)]
struct Args {
    which: Which,
    /// Where the CSV and SVG files go.
    #[arg(long, default_value = "out/experiments")]
    out: PathBuf,
    /// The integrator: ours (symplectic Euler) or the thesis's (explicit Euler).
    #[arg(long, value_enum, default_value = "symplectic")]
    integrator: Method,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

type Series = (String, Vec<(f64, f64)>);

fn plot(path: &Path, title: &str, y_label: &str, series: &[Series]) -> anyhow::Result<()> {
    let points = || series.iter().flat_map(|s| s.1.iter());
    let (x0, x1) = points().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = points()
        .filter(|p| p.1.is_finite())
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let root = SVGBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .draw()?;
    for (i, (name, pts)) in series.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                pts.iter().copied().filter(|p| p.1.is_finite()),
                colour.stroke_width(2),
            ))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn csv(path: &Path, header: &str, rows: impl Iterator<Item = String>) -> anyhow::Result<()> {
    let mut text = format!("{header}\n");
    for r in rows {
        let _ = writeln!(text, "{r}");
    }
    std::fs::write(path, text)?;
    Ok(())
}

/// A top view (x, y) of a world, a colour per structure.
fn picture(path: &Path, world: &World<Fixed>) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (480, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("tick {}", world.tick().0), ("sans-serif", 16))
        .margin(8)
        .build_cartesian_2d(-4.0..6.0, -3.0..7.0)?;
    let n = world.nodes();
    chart.draw_series(n.positions().iter().zip(n.structures()).map(|(p, s)| {
        let [x, y, _] = p.to_f64();
        Circle::new((x, y), 3, Palette99::pick(s.0 as usize).filled())
    }))?;
    root.present()?;
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    std::fs::create_dir_all(&args.out)?;
    let method = match args.integrator {
        Method::Symplectic => Integrator::Symplectic,
        Method::Explicit => Integrator::Explicit,
    };
    let tag = match args.integrator {
        Method::Symplectic => "symplectic",
        Method::Explicit => "explicit",
    };
    let file = |name: &str| args.out.join(format!("{name}-{tag}"));
    let all = args.which == Which::All;
    let mut summary = serde_json::Map::new();

    if all || args.which == Which::Basic {
        let d = experiments::basic::<Fixed>(method)?;
        csv(
            &file("basic").with_extension("csv"),
            "t,d",
            d.iter().map(|(t, d)| format!("{t},{d}")),
        )?;
        plot(
            &file("basic").with_extension("svg"),
            "1. basic behaviour: deformation d",
            "d",
            &[("d".into(), d.clone())],
        )?;
        let settled: Vec<f64> = [3.9, 6.9, 9.9, 13.9]
            .iter()
            .filter_map(|&t| d.iter().find(|r| r.0 >= t).map(|r| r.1))
            .collect();
        summary.insert("basic".into(), json!({"d_before_each_next_push": settled, "max_abs_d": d.iter().map(|r| r.1.abs()).fold(0.0, f64::max)}));
    }
    if all || args.which == Which::Conservation {
        let rows = experiments::conservation::<Fixed>(method, 0.0)?;
        csv(
            &file("conservation").with_extension("csv"),
            "t,px,py,pz,E,Lx,Ly,Lz",
            rows.iter().map(|r| {
                format!(
                    "{},{},{},{},{},{},{},{}",
                    r.t, r.p[0], r.p[1], r.p[2], r.e, r.l[0], r.l[1], r.l[2]
                )
            }),
        )?;
        let e: Vec<(f64, f64)> = rows.iter().map(|r| (r.t, r.e)).collect();
        plot(
            &file("conservation-energy").with_extension("svg"),
            "2. conservation: kinetic energy (no damping)",
            "E",
            &[("E".into(), e)],
        )?;
        let l: Vec<Series> = (0..3)
            .map(|k| {
                (
                    ["Lx", "Ly", "Lz"][k].into(),
                    rows.iter().map(|r| (r.t, r.l[k])).collect(),
                )
            })
            .collect();
        plot(
            &file("conservation-angular-momentum").with_extension("svg"),
            "2. conservation: angular momentum about the origin",
            "L",
            &l,
        )?;
        let table: Vec<_> = TABLE_TIMES
            .iter()
            .filter_map(|&t| rows.iter().find(|r| (r.t - t).abs() < 1e-6))
            .map(|r| json!({"t": r.t, "p": r.p, "E": r.e, "L": r.l}))
            .collect();
        summary.insert("conservation".into(), json!(table));
    }
    if all || args.which == Which::Rotation {
        let r = experiments::rotation::<Fixed>(method)?;
        csv(
            &file("rotation").with_extension("csv"),
            "t,x0,y0,z0,x1,y1,z1",
            r.iter().map(|(t, a, b)| {
                format!("{t},{},{},{},{},{},{}", a[0], a[1], a[2], b[0], b[1], b[2])
            }),
        )?;
        let tilt: Vec<(f64, f64)> = r
            .iter()
            .map(|(t, a, b)| {
                let axis = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                (
                    *t,
                    axis[2] / (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt(),
                )
            })
            .collect();
        let ends: Vec<Series> = vec![
            (
                "end 0 x".into(),
                r.iter().map(|(t, a, _)| (*t, a[0])).collect(),
            ),
            (
                "end 0 y".into(),
                r.iter().map(|(t, a, _)| (*t, a[1])).collect(),
            ),
            (
                "end 1 x".into(),
                r.iter().map(|(t, _, b)| (*t, b[0])).collect(),
            ),
            (
                "end 1 y".into(),
                r.iter().map(|(t, _, b)| (*t, b[1])).collect(),
            ),
        ];
        plot(
            &file("rotation-ends").with_extension("svg"),
            "3. rotation: centres of the end faces",
            "position",
            &ends,
        )?;
        plot(
            &file("rotation-axis").with_extension("svg"),
            "3. rotation: cos(angle of the axis to its start)",
            "cos",
            &[("cos".into(), tilt.clone())],
        )?;
        summary.insert(
            "rotation".into(),
            json!({"min_cos_axis": tilt.iter().map(|t| t.1).fold(1.0, f64::min)}),
        );
    }
    if all || args.which == Which::Determinism {
        let masks: Vec<u64> = (0..8).collect();
        let mut rows = Vec::new();
        for (scalar, results) in [
            (
                Fixed::NAME,
                experiments::determinism::<Fixed>(method, &masks)?,
            ),
            (f64::NAME, experiments::determinism::<f64>(method, &masks)?),
            (f32::NAME, experiments::determinism::<f32>(method, &masks)?),
        ] {
            let agree = results
                .windows(2)
                .all(|w| w[0].position == w[1].position && w[0].velocity == w[1].velocity);
            rows.push(json!({"scalar": scalar, "all_masks_agree": agree, "masks": results.iter().map(|m| json!({"mask": m.mask, "position": m.position, "velocity": m.velocity, "hash": format!("{:016x}", m.hash)})).collect::<Vec<_>>()}));
        }
        let text = rows.iter().flat_map(|r| {
            let scalar = r["scalar"].as_str().unwrap_or_default().to_owned();
            r["masks"]
                .as_array()
                .cloned()
                .unwrap_or_default()
                .into_iter()
                .map(move |m| {
                    format!(
                        "{scalar},{},{},{},{}",
                        m["mask"], m["position"], m["velocity"], m["hash"]
                    )
                })
        });
        csv(
            &file("determinism").with_extension("csv"),
            "scalar,mask,position,velocity,hash",
            text,
        )?;
        summary.insert("determinism".into(), json!(rows));
    }
    if all || args.which == Which::Destruction {
        let mut pictures = 0;
        let out = args.out.clone();
        let sizes = experiments::destruction::<Fixed>(method, 480, 60, |w| {
            if picture(
                &out.join(format!("destruction-{tag}-{:03}.svg", w.tick().0)),
                w,
            )
            .is_ok()
            {
                pictures += 1;
            }
        })?;
        csv(
            &file("destruction").with_extension("csv"),
            "t,structures,sizes",
            sizes.iter().map(|(t, s)| {
                format!(
                    "{t},{},{}",
                    s.len(),
                    s.iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join(" ")
                )
            }),
        )?;
        let count: Vec<(f64, f64)> = sizes.iter().map(|(t, s)| (*t, s.len() as f64)).collect();
        plot(
            &file("destruction-structures").with_extension("svg"),
            "5. destruction: number of structures",
            "structures",
            &[("structures".into(), count)],
        )?;
        summary.insert(
            "destruction".into(),
            json!({"pictures": pictures, "final_sizes": sizes.last().map(|s| s.1.clone())}),
        );
    }
    if args.json {
        println!("{}", serde_json::Value::Object(summary));
    } else {
        eprintln!("wrote CSV and SVG files to {}", args.out.display());
    }
    Ok(())
}
