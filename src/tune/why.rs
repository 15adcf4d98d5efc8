//! The words of a design: why each loop got its structure and method, a narrow feasible band
//! said with its numbers, and a refusal naming every method tried, and the models and
//! structures it had to work with.

use super::design::Method;
use super::{Ctx, LoopDesign};
use crate::base::Loop;
use crate::ident::models::Models;

/// A loop's error without its leading "loop: ", and of a search that found no ω only the
/// reason at the fastest ω tried (the one at the slowest says the same of another ω).
pub(super) fn bare(lp: Loop, e: &str) -> String {
    let p = format!("{lp}: ");
    let e = e.strip_prefix(&p).unwrap_or(e);
    let e = match (e.starts_with("no ω between"), e.find("; at ")) {
        (true, Some(i)) => &e[..i],
        _ => e,
    };
    e.replace(&p, "")
}

/// Why `m` designed the loop: the rule that chose it and, for IMC, what pole placement lacked.
pub(super) fn why_chosen(
    lp: Loop,
    m: Method,
    d: &LoopDesign,
    tried: &[(Method, String)],
) -> String {
    let band = band(d);
    let structure = d.structure.map(|s| s.as_str()).unwrap_or("?");
    let failed: Vec<String> = tried
        .iter()
        .map(|(t, e)| format!("{} fails: {}", t.as_str(), bare(lp, e)))
        .collect();
    match m {
        Method::PolePlacement if lp == Loop::Depth => format!(
            "{structure} by pole placement (docs/method.md §5.4, cascade over pitch): realisable{band}"
        ),
        Method::PolePlacement => format!(
            "{structure} by pole placement (Andersson (2019) eq. 2.52, docs/method.md §5): gains of the right sign{band}"
        ),
        Method::Imc if failed.is_empty() => format!(
            "{structure} by IMC (λ = 1/ω = {:.3} s): the spec asks for IMC",
            1.0 / d.omega
        ),
        Method::Imc => format!(
            "{structure} by IMC (λ = 1/ω = {:.3} s, the plant's pole kept): {}",
            1.0 / d.omega,
            failed.join("; ")
        ),
        // With the linear model's reason: why_linearised.
        Method::FeedbackLinearisation => {
            format!("{structure} by feedback linearisation (docs/method.md §5.9){band}")
        }
    }
}

/// Why the speed, pitch or heading loop is designed by feedback linearisation: the linear
/// model's failed gate and the surge, pitch or yaw model's Fit, with the band of ω.
pub(super) fn why_linearised(cx: &Ctx, lp: Loop, d: &LoopDesign) -> String {
    let (linear, model, integrator) = match lp {
        Loop::Speed => (cx.plants.speed.as_ref().err(), "surge", "u̇ = v"),
        Loop::Pitch | Loop::Depth => (cx.plants.pitch.as_ref().err(), "pitch", "θ̈ = v"),
        Loop::Heading => (cx.plants.heading.as_ref().err(), "yaw", "ψ̈ = v"),
    };
    let prefix = format!("{lp}: ");
    let linear = linear
        .map(|e| e.strip_prefix(&prefix).unwrap_or(e))
        .unwrap_or("the spec asks for it");
    let fit = d
        .model
        .as_ref()
        .and_then(|m| m.heldout_fit)
        .map(|f| format!("{f:.1} %"))
        .unwrap_or_else(|| "—".into());
    let band = band(d);
    format!(
        "{} by feedback linearisation of the {model} model (held-out Fit {fit}; docs/method.md §5.9), pole placement on {integrator}{band}: the linear {lp} model is unusable: {linear}",
        d.structure.map(|s| s.as_str()).unwrap_or("?")
    )
}

/// The feasible band of ω the design was chosen on, as " on ω in [lo, hi] rad/s" (empty when
/// ω was given).
fn band(d: &LoopDesign) -> String {
    d.omega_choice
        .as_ref()
        .and_then(|c| c.feasible)
        .map(|f| format!(" on ω in [{:.4}, {:.4}] rad/s", f[0], f[1]))
        .unwrap_or_default()
}

/// A feasible ω band narrower than a factor 1.5 is said with its numbers: another recording of
/// the same vehicle may find none, and the design's ω may move within it.
pub(super) fn narrow_band(lp: Loop, d: &mut LoopDesign) {
    if let Some([lo, hi]) = d.omega_choice.as_ref().and_then(|c| c.feasible) {
        if hi < 1.5 * lo {
            d.warnings.push(format!(
                "{lp}: the rules hold only for ω in [{lo:.4}, {hi:.4}] rad/s (a factor {:.2}): a narrow band; another recording may move ω within it or find none",
                hi / lo
            ));
        }
    }
}

/// The refusal of a loop no method could design: each method tried and why it failed.
pub(super) fn refusal(lp: Loop, tried: &[(Method, String)]) -> String {
    match tried {
        [(_, e)] => e.clone(),
        [(_, e), rest @ ..] if rest.iter().all(|(_, r)| r == e) => e.clone(),
        _ => format!(
            "{lp}: tried {}",
            tried
                .iter()
                .map(|(m, e)| format!("{}: {}", m.as_str(), bare(lp, e)))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    }
}

/// What a loop's design could try: the spec's methods on its linear model; the linearising law
/// on its nonlinear model (the linear one failed its gate; for depth, the cascade over the pitch
/// loop the law closes); or nothing (neither model passed; for depth, no pitch loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Tried {
    Linear,
    Law,
    Nothing,
}

impl Tried {
    /// From the loop's linear plant and its law's plant (each usable, or why not).
    pub(super) fn of<L, N>(linear: &Result<L, String>, law: &Result<N, String>) -> Tried {
        match (linear.is_ok(), law.is_ok()) {
            (true, _) => Tried::Linear,
            (false, true) => Tried::Law,
            (false, false) => Tried::Nothing,
        }
    }
}

/// What a refused loop's design had to work with: its linear and nonlinear models with their
/// held-out Fit (or why there is none), and the structures it tried and on which model (none,
/// when no model passed its gate).
pub(super) fn tried_models(models: &Models, lp: Loop, tried: Tried) -> String {
    let names: &[&str] = match lp {
        Loop::Speed => &["speed_linear", "surge"],
        Loop::Pitch | Loop::Depth => &["pitch_linear", "pitch"],
        Loop::Heading => &["heading_linear", "yaw"],
    };
    let each: Vec<String> = names
        .iter()
        .map(|n| match models.get(n) {
            None => format!("{n} (absent)"),
            Some(m) if m.error.is_some() => format!("{n} (not estimated)"),
            Some(m) => match m.chosen_result().and_then(|r| r.fit.heldout_mean) {
                Some(f) => format!("{n} (held-out Fit {f:.1} %)"),
                None => format!("{n} (no held-out Fit)"),
            },
        })
        .collect();
    format!(
        " [models: {}; structures: {}]",
        each.join(", "),
        structures(lp, tried)
    )
}

/// The structures a loop tried, and on which model it designed and checked them.
fn structures(lp: Loop, tried: Tried) -> &'static str {
    match (tried, lp) {
        (Tried::Linear, Loop::Speed) => "PI+feedforward by pole placement, PI by IMC, each designed on the linear model only (the nonlinear model checks them)",
        (Tried::Linear, Loop::Pitch) => "PID/PI by pole placement, PID by IMC, each designed on the linear model only (the nonlinear model checks them)",
        (Tried::Linear, Loop::Depth) => "PI by pole placement over the pitch loop, designed on the linear pitch model (the nonlinear models check it)",
        (Tried::Linear, Loop::Heading) => "PID/PI by pole placement, PD by IMC, each designed on the linear model only (the nonlinear model checks them)",
        (Tried::Law, Loop::Speed) => "PI by feedback linearisation of the surge model (the linear model failed its gate), designed on u̇ = v and checked on the surge model",
        (Tried::Law, Loop::Pitch) => "PID by feedback linearisation of the pitch model (the linear model failed its gate), designed on θ̈ = v and checked on the pitch model",
        (Tried::Law, Loop::Depth) => "PI by pole placement over the pitch loop the pitch law closes, designed on the pitch model linearised at rest and checked on the nonlinear models",
        (Tried::Law, Loop::Heading) => "PID by feedback linearisation of the yaw model (the linear model failed its gate), designed on ψ̈ = v and checked on the yaw model",
        (Tried::Nothing, Loop::Depth) => "none designed: there is no pitch loop to cascade over",
        (Tried::Nothing, _) => "none designed: neither the linear model nor the nonlinear one passes its gate",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tune::auto::{OmegaChoice, OmegaHow};
    use crate::tune::design::Structure;

    fn with_band(lo: f64, hi: f64) -> LoopDesign {
        LoopDesign {
            omega: hi,
            omega_choice: Some(OmegaChoice {
                how: OmegaHow::Auto,
                omega: hi,
                bound_by: "actuator room".into(),
                feasible: Some([lo, hi]),
            }),
            ..LoopDesign::blank(Loop::Heading)
        }
    }

    #[test]
    fn a_narrow_feasible_band_is_said_with_its_numbers() {
        let mut d = with_band(1.49, 2.0);
        narrow_band(Loop::Heading, &mut d);
        assert_eq!(d.warnings.len(), 1, "{:?}", d.warnings);
        assert!(
            d.warnings[0].contains("[1.4900, 2.0000]") && d.warnings[0].contains("1.34"),
            "{}",
            d.warnings[0]
        );
        let mut d = with_band(0.1, 2.0);
        narrow_band(Loop::Heading, &mut d);
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    }

    #[test]
    fn refusals_name_each_method_once_and_why_names_what_pole_placement_lacked() {
        let pp = "heading: no ω between 0.0025 and 2.5 rad/s keeps the rules: at 2.5 rad/s: heading: K_d < 0; at 0.0025 rad/s: heading: K_d < 0".to_string();
        let imc = "heading: at the spec's ω = 4.0000 rad/s: phase margin 10° < 45°".to_string();
        let r = refusal(
            Loop::Heading,
            &[
                (Method::PolePlacement, pp.clone()),
                (Method::Imc, imc.clone()),
            ],
        );
        assert!(
            r.starts_with("heading: tried pole placement: no ω between"),
            "{r}"
        );
        assert!(
            r.contains("; IMC: at the spec's ω = 4.0000") && !r.contains("at 0.0025"),
            "{r}"
        );
        // The same reason from every method (no plant): said once.
        let same = "heading: no model".to_string();
        let r = refusal(
            Loop::Heading,
            &[
                (Method::PolePlacement, same.clone()),
                (Method::Imc, same.clone()),
            ],
        );
        assert_eq!(r, same);
        let mut d = with_band(0.01, 0.3);
        d.structure = Some(Structure::PD);
        let why = why_chosen(
            Loop::Heading,
            Method::Imc,
            &d,
            &[(Method::PolePlacement, pp)],
        );
        assert!(
            why.starts_with("PD by IMC (λ = 1/ω = 3.333 s")
                && why.contains("pole placement fails: no ω"),
            "{why}"
        );
    }
}
