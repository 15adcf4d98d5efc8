//! The control laws beyond one PID per loop (docs/method.md §5.5–5.7): gain scheduling of the fin
//! loops over the measured speed, heading allocation between the rudders and the propeller
//! difference Δn (differential drive), and feedback linearisation of the speed, pitch and heading
//! loops.
//! Each is plain data in the gain set (what the design wrote, with the model parameters it
//! uses) and a pure function the autopilot calls every control step.

use serde::{Deserialize, Serialize};

/// The law a loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// The PID of the loop's table.
    #[default]
    Pid,
    /// Feedback linearisation (docs/method.md §5.5) with the parameters of
    /// `[feedback_linearisation.<loop>]`.
    FeedbackLinearised,
}

impl Law {
    pub fn is_pid(&self) -> bool {
        *self == Law::Pid
    }
    pub fn as_str(&self) -> &'static str {
        match self {
            Law::Pid => "pid",
            Law::FeedbackLinearised => "feedback_linearised",
        }
    }
}

/// Gain scheduling of the fin loops over the measured speed (docs/method.md §5.6): pitch and heading
/// gains × (u0/u)², depth gains × (u0/u) (its K_z ∝ 1/u0), u clamped to the scheduled range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Off: the fin loops run their gains as written at every speed.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// The speed the fin loops were designed at, m/s.
    pub design_speed_m_s: f64,
    /// The range the scaling follows, m/s; outside it the end's gains hold.
    pub min_speed_m_s: f64,
    pub max_speed_m_s: f64,
}

fn yes() -> bool {
    true
}

impl Schedule {
    /// The factor on the pitch and heading gains at speed `u` (and its square root for depth).
    pub fn fin_factor(&self, u: f64) -> f64 {
        if !self.enabled {
            return 1.0;
        }
        let u = u.clamp(self.min_speed_m_s, self.max_speed_m_s);
        (self.design_speed_m_s / u).powi(2)
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = self.design_speed_m_s > 0.0
            && self.min_speed_m_s > 0.0
            && self.min_speed_m_s <= self.max_speed_m_s
            && self.max_speed_m_s.is_finite();
        if ok {
            Ok(())
        } else {
            Err("needs 0 < min_speed_m_s ≤ max_speed_m_s (finite) and design_speed_m_s > 0".into())
        }
    }
}

/// How the heading loop's demand reaches the vehicle (docs/method.md §5.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Allocation {
    /// Rudders only (the decoupled design).
    #[default]
    Rudder,
    /// Rudders and the propeller difference Δn, weighted by their authority at the measured speed.
    Combined,
    /// The propeller difference alone (rudders held at 0: a rudder fault, or a vehicle without).
    Differential,
}

/// The heading allocation: the heading PID's output δ_v is a rudder angle at the design speed,
/// i.e. the yaw acceleration v = θ3·u0²·δ_v; it is delivered by b_r(u)·δr + θ4·D = v with
/// b_r = θ3·u² and D = |n1|n1 − |n2|n2 the differential thrust (yaw model, Andersson (2019) eq. 2.37f).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingAllocation {
    pub mode: Allocation,
    /// θ3 of the yaw model: ṙ per u²·δr, 1/m².
    pub rudder_authority: f64,
    /// θ4 of the yaw model: ṙ per RPM² of |n1|n1 − |n2|n2, (rad/s²)/RPM².
    pub differential_authority: f64,
    /// The speed the heading PID was designed at, m/s.
    pub design_speed_m_s: f64,
    /// The rudder limit, rad.
    pub rudder_limit_rad: f64,
    /// The largest Δn the allocation may use, RPM (besides the propellers' own headroom).
    pub max_dn_rpm: f64,
    /// Below this speed the rudder counts as without authority when it is the only actuator,
    /// m/s (the division by u² is guarded).
    #[serde(default = "min_rudder_speed")]
    pub min_speed_m_s: f64,
}

fn min_rudder_speed() -> f64 {
    0.2
}

/// One step of the allocation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Allocated {
    pub rudder_rad: f64,
    /// Propeller 1 runs n + Δn, propeller 2 n − Δn.
    pub dn_rpm: f64,
    /// The yaw acceleration asked for and the one delivered, rad/s².
    pub asked: f64,
    pub delivered: f64,
}

/// D(Δn) = |n+Δn|(n+Δn) − |n−Δn|(n−Δn): odd and increasing in Δn.
pub fn differential_thrust(n: f64, dn: f64) -> f64 {
    let s = |x: f64| x.abs() * x;
    s(n + dn) - s(n - dn)
}

/// The Δn in [−limit, limit] whose differential thrust is `d` (bisection on the monotone D).
pub fn dn_for(n: f64, d: f64, limit: f64) -> f64 {
    if limit <= 0.0 || d == 0.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (-limit, limit);
    if d >= differential_thrust(n, hi) {
        return hi;
    }
    if d <= differential_thrust(n, lo) {
        return lo;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if differential_thrust(n, mid) < d {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

impl HeadingAllocation {
    /// The Δn room around the speed loop's command `n` within [min_rpm, max_rpm].
    pub fn dn_room(&self, n: f64, min_rpm: f64, max_rpm: f64) -> f64 {
        (max_rpm - n).min(n - min_rpm).min(self.max_dn_rpm).max(0.0)
    }

    /// Splits the heading PID's output `delta_v` (rad, a rudder angle at the design speed) at
    /// speed `u` with the propellers at `n` RPM so that b_r(u)·δr + θ4·D = v, each actuator
    /// taken at its identified authority at this speed: the rudders first (they cost no
    /// propulsive power and leave the speed alone), Δn for what they cannot deliver — at low
    /// speed, where b_r = θ3·u² is small, or when they saturate — within the propellers'
    /// headroom `dn_room`.
    pub fn allocate(&self, delta_v: f64, u: f64, n: f64, dn_room: f64) -> Allocated {
        let v = self.rudder_authority * self.design_speed_m_s.powi(2) * delta_v;
        let r_max = match self.mode {
            Allocation::Differential => 0.0,
            _ => self.rudder_limit_rad,
        };
        let d_max = match self.mode {
            Allocation::Rudder => 0.0,
            _ => differential_thrust(n, dn_room),
        };
        let b_d = self.differential_authority;
        let b_r = if d_max * b_d == 0.0 {
            // The rudder alone: its authority guarded at low speed (the division by u²).
            self.rudder_authority * u.abs().max(self.min_speed_m_s).powi(2)
        } else {
            self.rudder_authority * u * u.abs()
        };
        let dr = if b_r != 0.0 && r_max > 0.0 {
            (v / b_r).clamp(-r_max, r_max)
        } else {
            0.0
        };
        let d = if b_d != 0.0 && d_max > 0.0 {
            ((v - b_r * dr) / b_d).clamp(-d_max, d_max)
        } else {
            0.0
        };
        Allocated {
            rudder_rad: dr,
            dn_rpm: dn_for(n, d, dn_room),
            asked: v,
            delivered: b_r * dr + b_d * d,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let finite = [
            self.rudder_authority,
            self.differential_authority,
            self.design_speed_m_s,
            self.rudder_limit_rad,
            self.min_speed_m_s,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || self.design_speed_m_s <= 0.0 || self.rudder_limit_rad <= 0.0 {
            return Err(
                "needs finite authorities, design_speed_m_s > 0 and rudder_limit_rad > 0".into(),
            );
        }
        if self.mode != Allocation::Rudder
            && (self.differential_authority == 0.0
                || self.max_dn_rpm.is_nan()
                || self.max_dn_rpm <= 0.0)
        {
            return Err(format!(
                "mode `{}` needs differential_authority ≠ 0 and max_dn_rpm > 0",
                self.mode.as_str()
            ));
        }
        Ok(())
    }
}

impl Allocation {
    pub fn as_str(&self) -> &'static str {
        match self {
            Allocation::Rudder => "rudder",
            Allocation::Combined => "combined",
            Allocation::Differential => "differential",
        }
    }
}

/// Feedback linearisation of the speed loop (docs/method.md §5.5): with the surge model
/// u̇ = θ1·u + θ2·|u|u + θ3·|n|n, the command |n|n = (v − θ1·u − θ2·|u|u)/θ3 makes u̇ = v, and
/// v = K_p·(r − u) + K_i·∫(r − u) places the poles at s² + 2ζωs + ω².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedLinearising {
    pub th1: f64,
    pub th2: f64,
    pub th3: f64,
    /// Gains of the linear law on u̇ = v: K_p = 2ζω (1/s), K_i = ω² (1/s²).
    pub kp: f64,
    pub ki: f64,
    /// Setpoint weight b: 0 leaves no reference zero, so the step follows
    /// ω²/(s² + 2ζωs + ω²).
    #[serde(default)]
    pub setpoint_weight: f64,
}

impl SpeedLinearising {
    /// The drag the law cancels, m/s².
    pub fn drag(&self, u: f64) -> f64 {
        self.th1 * u + self.th2 * u.abs() * u
    }
    /// The RPM for the acceleration `v` at speed `u`.
    pub fn rpm(&self, v: f64, u: f64) -> f64 {
        let nn = (v - self.drag(u)) / self.th3;
        nn.signum() * nn.abs().sqrt()
    }
    /// The acceleration the RPM `n` gives at speed `u` (the inverse of `rpm`).
    pub fn acceleration(&self, n: f64, u: f64) -> f64 {
        self.drag(u) + self.th3 * n.abs() * n
    }
    pub fn validate(&self) -> Result<(), String> {
        let all = [self.th1, self.th2, self.th3, self.kp, self.ki];
        if !all.iter().all(|v| v.is_finite()) || self.th3 <= 0.0 {
            return Err("needs finite parameters and th3 > 0 (thrust forward for n > 0)".into());
        }
        Ok(())
    }
}

/// Feedback linearisation of the pitch loop (docs/method.md §5.5): with the pitch model
/// q̇ = θ1·q + θ2·|q|q + θ3·sin θ + θ4·u²·δe + θ5, the command
/// δe = (v − θ1·q − θ2·|q|q − θ3·sin θ − θ5)/(θ4·u²) makes θ̈ ≈ v, and the PID
/// v = K_p·e + K_i·∫e − K_d·q places the poles at (s + αω)(s² + 2ζωs + ω²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PitchLinearising {
    pub th1: f64,
    pub th2: f64,
    pub th3: f64,
    pub th4: f64,
    #[serde(default)]
    pub th5: f64,
    /// The division by u² is guarded below this speed, m/s.
    pub min_speed_m_s: f64,
    /// K_p = (1 + 2ζα)ω² (1/s²), K_i = αω³ (1/s³), K_d = (α + 2ζ)ω (1/s).
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Setpoint weight b = 1/(1 + 2ζα): the reference zero −K_i/(b·K_p) cancels the pole at
    /// −αω, so the step follows ω²/(s² + 2ζωs + ω²).
    #[serde(default = "one")]
    pub setpoint_weight: f64,
}

fn one() -> f64 {
    1.0
}

impl PitchLinearising {
    /// The moment (per inertia) the law cancels, rad/s².
    pub fn cancelled(&self, q: f64, theta: f64) -> f64 {
        self.th1 * q + self.th2 * q.abs() * q + self.th3 * theta.sin() + self.th5
    }
    /// The elevator's authority at speed `u`, (rad/s²)/rad.
    pub fn authority(&self, u: f64) -> f64 {
        self.th4 * u.abs().max(self.min_speed_m_s).powi(2)
    }
    pub fn validate(&self) -> Result<(), String> {
        let all = [
            self.th1,
            self.th2,
            self.th3,
            self.th4,
            self.th5,
            self.min_speed_m_s,
            self.kp,
            self.ki,
            self.kd,
        ];
        if !all.iter().all(|v| v.is_finite()) || self.th4 == 0.0 || self.min_speed_m_s <= 0.0 {
            return Err("needs finite parameters, th4 ≠ 0 and min_speed_m_s > 0".into());
        }
        Ok(())
    }
}

/// Feedback linearisation of the heading loop (docs/method.md §5.5): with the yaw model
/// ṙ = θ1·r + θ2·|r|r + θ3·u²·δr + θ4·D + θ_uv·u·v + θ_pq·p·q (D = |n1|n1 − |n2|n2; the terms
/// the data did not choose are 0), the command
/// δr = (v − θ1·r − θ2·|r|r − θ4·D − θ_uv·u·v − θ_pq·p·q)/(θ3·u²) makes ψ̈ = ṙ = v, and the PID
/// v = K_p·(b·ψ_ref − ψ) + K_i·∫(ψ_ref − ψ) − K_d·r places the poles at (s + αω)(s² + 2ζωs + ω²).
/// The rudder limit bounds v to the accelerations it can deliver at the measured state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingLinearising {
    /// θ1, 1/s; θ2, 1/rad; θ3 (rudder authority), 1/m².
    pub th1: f64,
    #[serde(default)]
    pub th2: f64,
    pub th3: f64,
    /// θ4 (differential thrust), (rad/s²)/RPM².
    #[serde(default)]
    pub th4: f64,
    /// θ_uv (Munk moment and hull lift), 1/m².
    #[serde(default)]
    pub th_uv: f64,
    /// θ_pq, 1.
    #[serde(default)]
    pub th_pq: f64,
    /// The division by u² is guarded below this speed, m/s.
    pub min_speed_m_s: f64,
    /// K_p = (1 + 2ζα)ω² (1/s²), K_i = αω³ (1/s³), K_d = (α + 2ζ)ω (1/s).
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Setpoint weight b = 1/(1 + 2ζα): the step follows ω²/(s² + 2ζωs + ω²).
    #[serde(default = "one")]
    pub setpoint_weight: f64,
}

/// What the heading law reads besides ψ: the body rates and velocities, the differential thrust.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct YawState {
    /// Yaw, roll and pitch rate, rad/s.
    pub r: f64,
    pub p: f64,
    pub q: f64,
    /// Surge and sway velocity, m/s.
    pub u: f64,
    pub v: f64,
    /// |n1|n1 − |n2|n2, RPM².
    pub d: f64,
}

impl HeadingLinearising {
    /// The yaw acceleration the law cancels, rad/s².
    pub fn cancelled(&self, x: &YawState) -> f64 {
        self.th1 * x.r
            + self.th2 * x.r.abs() * x.r
            + self.th4 * x.d
            + self.th_uv * x.u * x.v
            + self.th_pq * x.p * x.q
    }
    /// The rudder's authority at speed `u`, (rad/s²)/rad.
    pub fn authority(&self, u: f64) -> f64 {
        self.th3 * u.abs().max(self.min_speed_m_s).powi(2)
    }
    /// The rudder angle for the yaw acceleration `v`, rad (unlimited).
    pub fn rudder(&self, v: f64, x: &YawState) -> f64 {
        (v - self.cancelled(x)) / self.authority(x.u)
    }
    pub fn validate(&self) -> Result<(), String> {
        let all = [
            self.th1,
            self.th2,
            self.th3,
            self.th4,
            self.th_uv,
            self.th_pq,
            self.min_speed_m_s,
            self.kp,
            self.ki,
            self.kd,
            self.setpoint_weight,
        ];
        if !all.iter().all(|v| v.is_finite()) || self.th3 == 0.0 || self.min_speed_m_s <= 0.0 {
            return Err("needs finite parameters, th3 ≠ 0 and min_speed_m_s > 0".into());
        }
        Ok(())
    }
}

/// The feedback-linearising laws a gain set carries.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Linearising {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<SpeedLinearising>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch: Option<PitchLinearising>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<HeadingLinearising>,
}

impl Linearising {
    pub fn is_empty(&self) -> bool {
        self.speed.is_none() && self.pitch.is_none() && self.heading.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alloc(mode: Allocation) -> HeadingAllocation {
        HeadingAllocation {
            mode,
            rudder_authority: -0.2,
            differential_authority: 2e-6,
            design_speed_m_s: 1.5,
            rudder_limit_rad: 0.35,
            max_dn_rpm: 500.0,
            min_speed_m_s: 0.2,
        }
    }

    #[test]
    fn the_differential_thrust_inverts() {
        for n in [0.0, 300.0, 900.0, -200.0] {
            for dn in [-400.0, -10.0, 0.0, 50.0, 350.0] {
                let d = differential_thrust(n, dn);
                assert!((dn_for(n, d, 500.0) - dn).abs() < 1e-6, "n {n} dn {dn}");
            }
        }
        // Both propellers forward: D = 4·n·Δn exactly.
        assert!((differential_thrust(600.0, 100.0) - 4.0 * 600.0 * 100.0).abs() < 1e-6);
    }

    #[test]
    fn the_allocation_delivers_what_is_asked_when_it_can() {
        let a = alloc(Allocation::Combined);
        for u in [0.0, 0.3, 1.0, 1.5, 2.0] {
            let n = 200.0 + 300.0 * u;
            let room = a.dn_room(n, -1000.0, 1000.0);
            let x = a.allocate(0.05, u, n, room);
            assert!(
                (x.delivered - x.asked).abs() < 1e-9 * x.asked.abs().max(1.0),
                "u {u}: {x:?}"
            );
            // Independent check of the delivered acceleration from the commands themselves.
            let again = a.rudder_authority * u * u * x.rudder_rad
                + a.differential_authority * differential_thrust(n, x.dn_rpm);
            assert!(
                (again - x.asked).abs() < 1e-6,
                "u {u}: {again} vs {}",
                x.asked
            );
        }
    }

    #[test]
    fn low_speed_goes_to_the_propellers_cruise_to_the_rudder() {
        let a = alloc(Allocation::Combined);
        // The rudders' share of the delivered yaw acceleration.
        let at = |u: f64| {
            let n = 100.0 + 400.0 * u;
            let x = a.allocate(0.02, u, n, a.dn_room(n, -1000.0, 1000.0));
            let rudder = a.rudder_authority * u * u * x.rudder_rad;
            (rudder / x.delivered, x)
        };
        assert!(at(0.0).0.abs() < 1e-12, "standstill: all to Δn");
        // 0.3 m/s: the rudders at their limit deliver what they can, Δn the rest.
        let (share, x) = at(0.3);
        let capacity = (a.rudder_authority * 0.09 * a.rudder_limit_rad).abs();
        assert!(
            (x.rudder_rad.abs() - a.rudder_limit_rad).abs() < 1e-12,
            "{x:?}"
        );
        assert!((share - capacity / x.asked.abs()).abs() < 1e-9 && share < 0.8);
        assert!((x.delivered - x.asked).abs() < 1e-12);
        // Cruise: the rudders alone, Δn unused.
        let (share, x) = at(2.0);
        assert!((share - 1.0).abs() < 1e-12 && x.dn_rpm == 0.0, "{x:?}");
    }

    #[test]
    fn a_saturated_rudder_hands_the_rest_to_the_propellers() {
        let a = alloc(Allocation::Combined);
        let (u, n) = (0.8, 500.0);
        let x = a.allocate(0.35, u, n, a.dn_room(n, -1000.0, 1000.0));
        let rudder_only = a.rudder_authority * u * u * 0.35_f64.copysign(x.rudder_rad);
        assert!(x.delivered.abs() > rudder_only.abs());
        assert!(x.rudder_rad.abs() <= a.rudder_limit_rad + 1e-12);
        assert!((x.delivered - x.asked).abs() < 1e-9 || x.dn_rpm.abs() >= 499.999);
    }

    #[test]
    fn modes_use_only_their_actuators() {
        let d = alloc(Allocation::Differential).allocate(0.1, 1.5, 600.0, 400.0);
        assert_eq!(d.rudder_rad, 0.0);
        assert!(d.dn_rpm != 0.0);
        let r = alloc(Allocation::Rudder).allocate(0.1, 1.5, 600.0, 400.0);
        assert_eq!(r.dn_rpm, 0.0);
        // At the design speed the rudder-only allocation is the PID output itself.
        assert!((r.rudder_rad - 0.1).abs() < 1e-12);
        // Below it, the rudder angle scales as (u0/u)²: the gain schedule.
        let slow = alloc(Allocation::Rudder).allocate(0.01, 0.75, 600.0, 400.0);
        assert!((slow.rudder_rad - 0.04).abs() < 1e-12);
    }

    #[test]
    fn speed_linearisation_inverts_the_surge_model() {
        let s = SpeedLinearising {
            th1: -0.05,
            th2: -0.1,
            th3: 4e-7,
            kp: 1.0,
            ki: 0.25,
            setpoint_weight: 0.0,
        };
        for (v, u) in [(0.1, 1.2), (-0.05, 0.5), (0.0, 2.0)] {
            let n = s.rpm(v, u);
            assert!((s.acceleration(n, u) - v).abs() < 1e-12);
        }
    }

    #[test]
    fn the_schedule_clamps_and_switches_off() {
        let mut s = Schedule {
            enabled: true,
            design_speed_m_s: 1.5,
            min_speed_m_s: 0.75,
            max_speed_m_s: 2.0,
        };
        assert!((s.fin_factor(0.75) - 4.0).abs() < 1e-12);
        assert!((s.fin_factor(0.1) - 4.0).abs() < 1e-12);
        assert!((s.fin_factor(3.0) - (1.5f64 / 2.0).powi(2)).abs() < 1e-12);
        s.enabled = false;
        assert_eq!(s.fin_factor(0.75), 1.0);
    }
}
