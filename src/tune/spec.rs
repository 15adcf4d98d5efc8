//! The design specification (METHOD.md §5): ω, ζ, α per loop, limits, gates and the verification
//! steps. Defaults are chosen so that the nominal reference steps do not saturate the actuators
//! of the nominal vehicle; every value can be overridden in a TOML file (`--spec`).

use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopSpec {
    /// Closed-loop speed ω, rad/s.
    pub omega: f64,
    /// Damping ζ of the dominant pair.
    pub zeta: f64,
    /// The third pole at −αω (PID loops).
    #[serde(default = "one")]
    pub alpha: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthSpec {
    pub omega: f64,
    pub zeta: f64,
    /// θ_ref limit, deg.
    pub theta_ref_limit_deg: f64,
    /// Required ω_θ/ω_z.
    pub separation: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gates {
    /// A loop model with a lower held-out Fit (%) is refused.
    pub min_heldout_fit: f64,
    /// A loop model whose key parameters' σ/|value| exceeds this is refused.
    pub max_relative_std: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Steps {
    pub speed_m_s: f64,
    pub depth_m: f64,
    pub heading_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub max_rpm: f64,
    pub fin_limit_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    pub speed: LoopSpec,
    pub pitch: LoopSpec,
    pub depth: DepthSpec,
    pub heading: LoopSpec,
    /// Speeds at which the fin-loop gains are tabulated (K(u) = K(u0)(u0/u)²), m/s.
    pub schedule_speeds_m_s: Vec<f64>,
    pub gates: Gates,
    pub steps: Steps,
    pub limits: Limits,
}

pub const DEFAULT_SPEC_TOML: &str = include_str!("default_spec.toml");

fn table(text: &str, origin: &str) -> anyhow::Result<toml::Table> {
    toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {}", e.to_string().trim_end()))
}

impl Default for Spec {
    fn default() -> Self {
        let t = table(DEFAULT_SPEC_TOML, "the default spec").expect("the default spec is TOML");
        Spec::finish(t, "the default spec").expect("the default spec is valid")
    }
}

impl Spec {
    /// A spec file: only the keys it gives override the defaults.
    pub fn from_toml(text: &str, origin: &str) -> anyhow::Result<Spec> {
        let mut merged = table(DEFAULT_SPEC_TOML, "the default spec")?;
        merge(&mut merged, table(text, origin)?);
        Spec::finish(merged, origin)
    }

    fn finish(t: toml::Table, origin: &str) -> anyhow::Result<Spec> {
        let spec: Spec = t.try_into().map_err(|e: toml::de::Error| {
            anyhow::anyhow!("{origin}: {}", e.to_string().trim_end())
        })?;
        spec.validate(origin)?;
        Ok(spec)
    }

    pub fn load(path: &Path) -> anyhow::Result<Spec> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        Spec::from_toml(&text, &path.display().to_string())
    }

    fn validate(&self, origin: &str) -> anyhow::Result<()> {
        let ok = |name: &str, l: &LoopSpec| {
            if !(l.omega > 0.0
                && l.omega < 100.0
                && l.zeta > 0.0
                && l.zeta < 10.0
                && l.alpha > 0.0
                && l.alpha < 100.0)
            {
                anyhow::bail!("{origin}: [{name}] needs 0 < omega < 100 rad/s, 0 < zeta < 10, 0 < alpha < 100");
            }
            Ok(())
        };
        ok("speed", &self.speed)?;
        ok("pitch", &self.pitch)?;
        ok("heading", &self.heading)?;
        let d = &self.depth;
        if !(d.omega > 0.0
            && d.zeta > 0.0
            && d.theta_ref_limit_deg > 0.0
            && d.theta_ref_limit_deg < 90.0
            && d.separation >= 1.0)
        {
            anyhow::bail!("{origin}: [depth] needs omega, zeta > 0, 0 < theta_ref_limit_deg < 90, separation >= 1");
        }
        if self
            .schedule_speeds_m_s
            .iter()
            .any(|u| !(*u > 0.05 && *u < 10.0))
        {
            anyhow::bail!("{origin}: schedule_speeds_m_s must be in (0.05, 10) m/s");
        }
        if !(self.limits.max_rpm > 0.0
            && self.limits.fin_limit_deg > 0.0
            && self.limits.fin_limit_deg < 90.0)
        {
            anyhow::bail!("{origin}: [limits] must be positive (fin_limit_deg < 90)");
        }
        Ok(())
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_parses_and_overrides_merge() {
        let d = Spec::default();
        let s = Spec::from_toml("[pitch]\nomega = 0.5\n", "over.toml").unwrap();
        assert_eq!(s.pitch.omega, 0.5);
        assert_eq!(s.pitch.zeta, d.pitch.zeta);
        assert_eq!(s.speed, d.speed);
    }

    #[test]
    fn bad_spec_names_the_key() {
        let e = Spec::from_toml("[pitch]\nomega = -1.0\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("[pitch]"), "{e}");
        let e = Spec::from_toml("[pitch]\nomegaa = 1.0\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("omegaa"), "{e}");
    }
}
