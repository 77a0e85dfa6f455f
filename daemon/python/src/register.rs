//! `seafuse.register`: the registration `seafuse register` runs, with its
//! settings taken the way the CLI takes its flags, so the same input gives
//! the same figures as `seafuse register --json`, bit for bit.

use crate::clouds::{CloudArg, CloudSource};
use crate::errors;
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use seafuse_config::{Config, ModelPlacement, RegistrationConfig};
use seafuse_core::registration::{self, CoarseMethod, Params, PreparedModel, Registration};
use std::path::PathBuf;

/// The options of `seafuse register`, by the same names (without `--`).
pub struct Options {
    pub config: Option<PathBuf>,
    pub voxel: Option<f64>,
    pub coarse_cell: Option<f64>,
    pub yaw_step: Option<f64>,
    pub estimate_scale: bool,
    pub min_fitness: Option<f64>,
    pub min_overlap: Option<usize>,
    pub coarse: Option<String>,
    pub max_tilt: Option<f64>,
    pub global_voxel: Option<f64>,
    pub global_iterations: Option<usize>,
    pub seed: Option<u64>,
    pub placement_origin: Option<Vec<f64>>,
    pub placement_heading: Option<f64>,
    pub placement_scale: Option<f64>,
}

fn coarse_method(text: &str) -> Option<CoarseMethod> {
    match text {
        "auto" => Some(CoarseMethod::Auto),
        "gravity" => Some(CoarseMethod::Gravity),
        "global" => Some(CoarseMethod::Global),
        _ => None,
    }
}

/// The config's `[registration]` (or the defaults), the options on top,
/// validated as the service would: the CLI's `settings`, option for flag.
fn params(py: Python<'_>, o: &Options) -> PyResult<Params> {
    let mut c = match &o.config {
        Some(path) => {
            Config::load(path).map_err(|e| errors::input(py, e.to_string(), path))?.registration
        }
        None => RegistrationConfig::default(),
    };
    c.voxel_m = o.voxel.or(c.voxel_m);
    c.coarse_cell_m = o.coarse_cell.or(c.coarse_cell_m);
    c.yaw_step_deg = o.yaw_step.or(c.yaw_step_deg);
    c.estimate_scale |= o.estimate_scale;
    c.min_fitness = o.min_fitness.unwrap_or(c.min_fitness);
    c.min_overlap = o.min_overlap.unwrap_or(c.min_overlap);
    c.max_tilt_deg = o.max_tilt.unwrap_or(c.max_tilt_deg);
    c.global_voxel_m = o.global_voxel.or(c.global_voxel_m);
    c.global_iterations = o.global_iterations.unwrap_or(c.global_iterations);
    c.seed = o.seed.unwrap_or(c.seed);
    if let Some(origin) = &o.placement_origin {
        let origin = match origin.as_slice() {
            [e, n, z] => [*e, *n, *z],
            [e, n] => [*e, *n, 0.0],
            _ => {
                let message = format!(
                    "placement_origin: expected (E, N) or (E, N, Z), got {} numbers",
                    origin.len()
                );
                return Err(errors::settings(py, message));
            }
        };
        let heading = o.placement_heading.unwrap_or(0.0);
        let scale = o.placement_scale.unwrap_or(1.0);
        c.placement = Some(ModelPlacement::new(origin, heading, scale));
    } else if o.placement_heading.is_some() || o.placement_scale.is_some() {
        let message = "placement_heading and placement_scale need placement_origin".to_string();
        return Err(errors::settings(py, message));
    }
    let problems = c.problems();
    if !problems.is_empty() {
        let text: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
        return Err(errors::settings(
            py,
            format!("bad registration settings: {}", text.join("; ")),
        ));
    }
    let mut params = Params::from_config(&c);
    if let Some(name) = &o.coarse {
        params.coarse = coarse_method(name).ok_or_else(|| {
            errors::settings(py, format!("coarse: expected auto, gravity or global, got {name:?}"))
        })?;
    }
    Ok(params)
}

/// Why a run gave no registration, sorted out once the GIL is back.
enum Failure {
    Cloud(seafuse_core::cloud::CloudError),
    Model(String, registration::RegistrationError),
    Register(registration::RegistrationError),
}

/// What `register` found: the transform (soundings → model, row-major
/// 4×4) and the figures of `seafuse register --json`.
#[pyclass(frozen, module = "seafuse")]
pub struct RegistrationResult {
    reg: Registration,
    /// `seafuse register --json`'s object without `ok` and `seconds.load`.
    json: String,
}

#[pymethods]
impl RegistrationResult {
    /// Soundings → model, 4×4 row-major (float64).
    #[getter]
    fn transform<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self.reg.transform.iter().map(|r| r.to_vec()).collect();
        // Four rows of four: the shape cannot be ragged.
        PyArray2::from_vec2(py, &rows).unwrap_or_else(|_| PyArray2::zeros(py, [4, 4], false))
    }
    /// Fraction of the soundings over the model within the threshold of it.
    #[getter]
    fn fitness(&self) -> f64 {
        self.reg.metrics.fitness
    }
    /// RMS distance of the inliers to the model, metres.
    #[getter]
    fn inlier_rmse(&self) -> f64 {
        self.reg.metrics.inlier_rmse
    }
    /// RMS distance of every sounding over the model, metres.
    #[getter]
    fn rmse(&self) -> f64 {
        self.reg.metrics.rmse
    }
    #[getter]
    fn mean_distance(&self) -> f64 {
        self.reg.metrics.mean_distance
    }
    #[getter]
    fn std_distance(&self) -> f64 {
        self.reg.metrics.std_distance
    }
    /// Inlier pairs (sounding, model point).
    #[getter]
    fn correspondences(&self) -> usize {
        self.reg.metrics.correspondences
    }
    /// Soundings over the model's footprint.
    #[getter]
    fn overlapping(&self) -> usize {
        self.reg.metrics.overlapping
    }
    #[getter]
    fn converged(&self) -> bool {
        self.reg.converged
    }
    /// Directions the geometry does not constrain: "x", "y", "z", "roll", "pitch", "yaw".
    #[getter]
    fn degenerate(&self) -> Vec<&'static str> {
        self.reg.degenerate.iter().map(|d| d.name()).collect()
    }
    /// Scale factor (1 unless `estimate_scale`).
    #[getter]
    fn scale(&self) -> f64 {
        self.reg.scale
    }
    /// Fine working resolution, metres.
    #[getter]
    fn voxel(&self) -> f64 {
        self.reg.voxel
    }
    /// Every figure as the CLI's `--json` object (without `ok`), as JSON text.
    fn to_json(&self) -> &str {
        &self.json
    }
    fn __repr__(&self) -> String {
        let m = &self.reg.metrics;
        format!(
            "RegistrationResult(fitness={:.4}, inlier_rmse={:.4}, correspondences={}, converged={})",
            m.fitness, m.inlier_rmse, m.correspondences, self.reg.converged
        )
    }
}

/// Registers soundings against a model: the native half of `seafuse.register`.
#[pyfunction]
#[pyo3(signature = (
    model, soundings, *, initial=None, config=None, voxel=None, coarse_cell=None,
    yaw_step=None, estimate_scale=false, min_fitness=None, min_overlap=None, coarse=None,
    max_tilt=None, global_voxel=None, global_iterations=None, seed=None,
    placement_origin=None, placement_heading=None, placement_scale=None
))]
#[allow(clippy::too_many_arguments)]
pub fn register(
    py: Python<'_>,
    model: CloudArg<'_>,
    soundings: CloudArg<'_>,
    initial: Option<PyReadonlyArray2<'_, f64>>,
    config: Option<PathBuf>,
    voxel: Option<f64>,
    coarse_cell: Option<f64>,
    yaw_step: Option<f64>,
    estimate_scale: bool,
    min_fitness: Option<f64>,
    min_overlap: Option<usize>,
    coarse: Option<String>,
    max_tilt: Option<f64>,
    global_voxel: Option<f64>,
    global_iterations: Option<usize>,
    seed: Option<u64>,
    placement_origin: Option<Vec<f64>>,
    placement_heading: Option<f64>,
    placement_scale: Option<f64>,
) -> PyResult<RegistrationResult> {
    let options = Options {
        config,
        voxel,
        coarse_cell,
        yaw_step,
        estimate_scale,
        min_fitness,
        min_overlap,
        coarse,
        max_tilt,
        global_voxel,
        global_iterations,
        seed,
        placement_origin,
        placement_heading,
        placement_scale,
    };
    let params = params(py, &options)?;
    let initial = match initial {
        Some(a) => Some(matrix(py, &a)?),
        None => None,
    };
    let model = CloudSource::from_arg(py, model, "model")?;
    let soundings = CloudSource::from_arg(py, soundings, "soundings")?;
    let model_name = model.name();
    let run = py.detach(move || -> Result<Registration, Failure> {
        // The soundings are read while the model is read and prepared, as
        // the CLI does; a file that cannot be read is named first.
        std::thread::scope(|s| {
            let reading = s.spawn(move || soundings.load());
            let model_cloud = model.load();
            let prepared = model_cloud.map_err(Failure::Cloud).map(|m| {
                PreparedModel::new(&m, &params).map_err(|e| Failure::Model(model_name, e))
            });
            let soundings = match reading.join() {
                Ok(s) => s.map_err(Failure::Cloud)?,
                Err(panic) => std::panic::resume_unwind(panic),
            };
            let prepared = prepared??;
            match &initial {
                Some(t) => registration::refine(&prepared, &soundings, t, &params),
                None => registration::register(&prepared, &soundings, &params),
            }
            .map_err(Failure::Register)
        })
    });
    let reg = match run {
        Ok(r) => r,
        Err(Failure::Cloud(e)) => return Err(errors::cloud(py, &e)),
        Err(Failure::Model(name, e)) => {
            let message = format!("cannot prepare model {name}: {e}");
            return Err(errors::error(py, errors::Kind::NoResult, message, None));
        }
        Err(Failure::Register(e)) => return Err(errors::no_result(py, &e)),
    };
    let json = serde_json::to_string(&reg)
        .map_err(|e| errors::settings(py, format!("cannot write the result as JSON: {e}")))?;
    Ok(RegistrationResult { reg, json })
}

fn matrix(py: Python<'_>, a: &PyReadonlyArray2<'_, f64>) -> PyResult<[[f64; 4]; 4]> {
    let view = a.as_array();
    if view.shape() != [4, 4] {
        let message = format!("initial: expected a 4×4 array, got shape {:?}", view.shape());
        return Err(errors::settings(py, message));
    }
    let mut m = [[0.0; 4]; 4];
    for ((i, j), v) in view.indexed_iter() {
        if let Some(x) = m.get_mut(i).and_then(|r| r.get_mut(j)) {
            *x = *v;
        }
    }
    Ok(m)
}
