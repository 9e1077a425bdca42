//! Sensing (`[sensing]`, issue 22): the line of sight (docs/model.md, "Line
//! of sight"), and uncertain sensing and fused reports (docs/model.md,
//! "Uncertain sensing and fused reports"): the detection model (`disc`, the
//! paper's, or `falloff`, a detection probability that falls with distance),
//! Gaussian noise on the perceived threat positions and how the threat
//! analysis fuses the observations of one threat. Every key's default is the
//! paper's exact, certain sensing: the table at its defaults draws nothing and
//! changes no output.

use serde::{Deserialize, Serialize};

use super::decl::{param_table, KernelValue};

/// The detection model of a (defender, threat) pair within `rho_threat(k)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Detection {
    /// Certain detection inside `rho_threat(k)` (the paper's, default).
    #[default]
    Disc,
    /// A detection draw per pair and step with a probability that is 1 up to
    /// `falloff_start * rho_threat(k)` and falls smoothly (a raised cosine) to
    /// `p_edge` at `rho_threat(k)`.
    Falloff,
}

impl KernelValue for Detection {
    type Gpu = u32;
    fn gpu(self) -> u32 {
        match self {
            Detection::Disc => 0,
            Detection::Falloff => 1,
        }
    }
}

/// How the analysis estimates a perceived threat's position from the
/// observations of it (with `noise_sigma > 0`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Fusion {
    /// The inverse-variance weighted mean of every successful observation of
    /// the threat this step (default).
    #[default]
    Fused,
    /// The observation of the nearest detecting defender alone (each report
    /// is one sensor's).
    Own,
}

impl KernelValue for Fusion {
    type Gpu = u32;
    fn gpu(self) -> u32 {
        match self {
            Fusion::Fused => 0,
            Fusion::Own => 1,
        }
    }
}

param_table! {
    /// Uncertain sensing and the fusion of threat reports (issue 22).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct SensingParams [s] kernel(sensing_kernel) {
        line_of_sight: bool = false, any, "", extension, "An obstacle on the segment between two agents blocks the detection of a threat and the link between two defense agents (docs/model.md, \"Line of sight\")" => kernel;
        detection: Detection = Detection::Disc, any, "", extension, "Detection model: `\"disc\"` (certain inside `rho_threat(k)`, the paper's) or `\"falloff\"` (probability 1 up to `falloff_start * rho_threat(k)`, then a raised cosine down to `p_edge` at `rho_threat(k)`; one draw per pair and step)" => kernel;
        falloff_start: f32 = 0.5, real(>= 0.0, < 1.0), "", extension, "Falloff: the fraction of `rho_threat(k)` up to which detection is certain" => kernel;
        p_edge: f32 = 0.25, real(>= 0.0, <= 1.0), "", extension, "Falloff: the detection probability at `rho_threat(k)`" => kernel;
        noise_sigma: f32 = 0.0, real(>= 0.0, <= 1e4), "length", extension, "Standard deviation per component of the Gaussian noise on an observed threat position at the edge of the detection range, `sigma(d) = noise_sigma (noise_near + (1 - noise_near) d / rho_threat(k))`; 0: exact observations (the analysis reads the true positions)" => kernel;
        noise_near: f32 = 0.25, real(> 0.0, <= 1.0), "", extension, "The noise's standard deviation at distance 0 as a fraction of `noise_sigma` (1: the same at every distance)" => kernel;
        fusion: Fusion = Fusion::Fused, any, "", extension, "How the analysis estimates a perceived threat's position when `noise_sigma > 0`: `\"fused\"` (the inverse-variance weighted mean of every successful observation) or `\"own\"` (the nearest detecting defender's observation alone)" => kernel;
    }
}

impl SensingParams {
    /// Whether every key is at its default (the table is then left out of
    /// written scenarios, so their bytes and identity are unchanged).
    pub fn is_default(&self) -> bool {
        *self == SensingParams::default()
    }
}
