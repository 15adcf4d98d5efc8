//! The propellers as the models read them: one speed for both thrusters (the surge thrust
//! (|n1|n1 + |n2|n2)/2 and the speed loop's n of docs/method.md §3), also on a vehicle with a
//! single propeller, whose log has no thruster 2.

/// Thruster 2's speed as the models read it (RPM): its own, or, on a single-propeller vehicle
/// (`n2` None), thruster 1's, which stands for both: the mean thrust is the one propeller's and
/// the differential thrust is zero.
pub fn second(n1: f64, n2: Option<f64>) -> f64 {
    n2.unwrap_or(n1)
}

/// The propellers' mean speed as the models read it (RPM): (n1 + n2)/2 with [`second`]'s n2, so
/// a single propeller's own speed.
pub fn mean(n1: f64, n2: Option<f64>) -> f64 {
    0.5 * (n1 + second(n1, n2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_propeller_stands_for_both() {
        assert_eq!(mean(800.0, Some(600.0)), 700.0);
        assert_eq!(mean(800.0, None), 800.0);
        assert_eq!(second(800.0, None), 800.0);
        assert_eq!(second(800.0, Some(0.0)), 0.0);
    }
}
