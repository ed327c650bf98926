//! The scenario file as serde reads it: every validated field carries its
//! span (`toml::Spanned`), every table denies unknown fields.

use serde::Deserialize;
use toml::Spanned;

pub(super) type S<T> = Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Raw {
    pub dimension: S<i64>,
    #[serde(rename = "box")]
    pub box_: S<RawBox>,
    pub time: S<RawTime>,
    pub search: Option<S<RawSearch>>,
    pub contact: S<RawContact>,
    pub body_forces: Option<RawBody>,
    #[serde(default)]
    pub walls: Vec<S<RawWall>>,
    #[serde(default)]
    pub outlets: Vec<S<RawOutlet>>,
    #[serde(default)]
    pub insert: Vec<S<RawInsert>>,
    #[serde(default)]
    pub particles: Vec<S<RawSource>>,
    #[serde(default)]
    pub materials: Vec<S<RawMaterial>>,
    pub output: Option<RawOutput>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInsert {
    pub region_min: S<Vec<f64>>,
    pub region_max: S<Vec<f64>>,
    pub rate: Option<S<f64>>,
    pub count: Option<S<i64>>,
    pub mass_rate: Option<S<f64>>,
    pub mass: Option<S<f64>>,
    pub radius: Option<S<f64>>,
    pub radius_range: Option<S<Vec<f64>>>,
    pub size_distribution: Option<S<String>>,
    pub radius_mean: Option<S<f64>>,
    pub radius_std: Option<S<f64>>,
    pub radius_median: Option<S<f64>>,
    pub radius_sigma: Option<S<f64>>,
    pub radii: Option<S<Vec<f64>>>,
    pub fractions: Option<S<Vec<f64>>>,
    pub fractions_by: Option<S<String>>,
    pub density: S<f64>,
    pub mass_model: Option<S<String>>,
    pub inertia: Option<S<String>>,
    pub velocity: Option<S<Vec<f64>>>,
    pub material: Option<S<String>>,
    #[serde(rename = "type")]
    pub kind: Option<S<i64>>,
    pub seed: Option<u64>,
    pub interval: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOutlet {
    pub region_min: S<Vec<f64>>,
    pub region_max: S<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMaterial {
    pub name: S<String>,
    pub youngs_modulus: Option<S<f64>>,
    pub poisson_ratio: Option<S<f64>>,
    pub restitution: Option<S<f64>>,
    pub friction: Option<S<f64>>,
    pub rolling_friction: Option<S<f64>>,
    pub density: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBox {
    pub min: S<Vec<f64>>,
    pub max: S<Vec<f64>>,
    pub periodic: Option<S<Vec<String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTime {
    pub dt: S<f64>,
    pub duration: Option<S<f64>>,
    pub steps: Option<S<i64>>,
    pub integrator: Option<S<String>>,
    pub settle_kinetic: Option<S<f64>>,
    pub settle_time: Option<S<f64>>,
    pub stop_when: Option<S<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSearch {
    pub method: Option<S<String>>,
    pub cell_size: Option<S<f64>>,
    pub skin: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawContact {
    pub particle: S<RawLaw>,
    pub wall: Option<S<RawLaw>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLaw {
    pub law: S<String>,
    pub k_r: Option<S<f64>>,
    pub youngs_modulus: Option<S<f64>>,
    pub poisson_ratio: Option<S<f64>>,
    pub alpha: Option<S<f64>>,
    pub beta: Option<S<f64>>,
    pub k_v: Option<S<f64>>,
    pub gamma_n: Option<S<f64>>,
    pub restitution: Option<S<f64>>,
    pub damping_ratio: Option<S<f64>>,
    pub repulsive_only: Option<bool>,
    pub restitution_speed: Option<S<f64>>,
    pub convention: Option<S<String>>,
    pub friction: Option<S<f64>>,
    pub tangential: Option<S<String>>,
    pub k_t: Option<S<f64>>,
    pub gamma_t: Option<S<f64>>,
    pub lever: Option<S<String>>,
    pub slip: Option<S<String>>,
    pub history: Option<S<String>>,
    pub rolling: Option<S<String>>,
    pub rolling_friction: Option<S<f64>>,
    pub k_roll: Option<S<f64>>,
    pub gamma_roll: Option<S<f64>>,
    pub twisting: Option<S<String>>,
    pub k_twist: Option<S<f64>>,
    pub gamma_twist: Option<S<f64>>,
    pub twisting_friction: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBody {
    pub gravity: Option<S<Vec<f64>>>,
    pub electric_field: Option<S<Vec<f64>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWall {
    pub kind: S<String>,
    pub sides: Option<S<Vec<String>>>,
    pub point: Option<S<Vec<f64>>>,
    pub normal: Option<S<Vec<f64>>>,
    pub count: Option<S<i64>>,
    pub spacing: Option<S<f64>>,
    pub radius: Option<S<f64>>,
    pub inner_radius: Option<S<f64>>,
    pub material: Option<S<String>>,
    pub velocity: Option<S<Vec<f64>>>,
    pub amplitude: Option<S<Vec<f64>>>,
    pub frequency: Option<S<f64>>,
    pub axis: Option<S<Vec<f64>>>,
    pub inside: Option<S<bool>>,
    pub angular_velocity: Option<S<f64>>,
    pub force: Option<S<f64>>,
    pub pressure: Option<S<f64>>,
    pub max_speed: Option<S<f64>>,
    pub gain: Option<S<f64>>,
    pub file: Option<S<String>>,
    pub scale: Option<S<f64>>,
    pub offset: Option<S<Vec<f64>>>,
    pub axis_point: Option<S<Vec<f64>>>,
    pub points: Option<S<Vec<Vec<f64>>>>,
    pub closed: Option<S<bool>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSource {
    pub source: S<String>,
    // common
    pub radius: Option<S<f64>>,
    pub radius_range: Option<S<Vec<f64>>>,
    pub size_distribution: Option<S<String>>,
    pub radius_mean: Option<S<f64>>,
    pub radius_std: Option<S<f64>>,
    pub radius_median: Option<S<f64>>,
    pub radius_sigma: Option<S<f64>>,
    pub radii: Option<S<Vec<f64>>>,
    pub fractions: Option<S<Vec<f64>>>,
    pub fractions_by: Option<S<String>>,
    pub mass: Option<S<f64>>,
    pub density: Option<S<f64>>,
    pub mass_model: Option<S<String>>,
    pub velocity: Option<S<Vec<f64>>>,
    pub charge: Option<f64>,
    #[serde(rename = "type")]
    pub kind: Option<S<i64>>,
    pub frozen: Option<bool>,
    pub material: Option<S<String>>,
    pub inertia: Option<S<String>>,
    pub angular_velocity: Option<S<Vec<f64>>>,
    pub velocity_jitter: Option<S<f64>>,
    // a frozen group's rigid motion (with velocity, angular_velocity)
    pub amplitude: Option<S<Vec<f64>>>,
    pub frequency: Option<S<f64>>,
    pub axis_point: Option<S<Vec<f64>>>,
    // list
    pub particles: Option<Vec<S<RawListParticle>>>,
    // csv
    pub file: Option<S<String>>,
    // lattice
    pub lattice: Option<S<String>>,
    pub origin: Option<S<Vec<f64>>>,
    pub counts: Option<S<Vec<i64>>>,
    pub spacing: Option<S<f64>>,
    // random
    pub region_min: Option<S<Vec<f64>>>,
    pub region_max: Option<S<Vec<f64>>>,
    pub count: Option<S<i64>>,
    pub seed: Option<u64>,
    pub max_attempts: Option<S<i64>>,
    pub overlap_tolerance: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawListParticle {
    pub pos: S<Vec<f64>>,
    pub vel: Option<S<Vec<f64>>>,
    pub radius: Option<S<f64>>,
    pub mass: Option<S<f64>>,
    pub charge: Option<f64>,
    #[serde(rename = "type")]
    pub kind: Option<S<i64>>,
    pub angular_velocity: Option<S<Vec<f64>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOutput {
    pub interval: Option<S<f64>>,
    pub every: Option<S<i64>>,
    pub overlap_limit: Option<S<f64>>,
    pub formats: Option<S<Vec<String>>>,
    pub stress_axis: Option<S<String>>,
    pub stress_bins: Option<S<i64>>,
    pub fields_kernel: Option<S<String>>,
    pub fields_width: Option<S<f64>>,
    pub fields_spacing: Option<S<f64>>,
    pub files_interval: Option<S<f64>>,
    pub files_every: Option<S<i64>>,
    pub checkpoint_interval: Option<S<f64>>,
    pub checkpoint_every: Option<S<i64>>,
    pub frames: Option<S<Vec<String>>>,
    pub frames_interval: Option<S<f64>>,
    pub frames_every: Option<S<i64>>,
    pub video: Option<S<String>>,
    pub video_fps: Option<S<i64>>,
    pub color_by: Option<S<String>>,
    pub color_range: Option<S<Vec<f64>>>,
    pub image_width: Option<S<i64>>,
    pub view: Option<S<Vec<f64>>>,
}
