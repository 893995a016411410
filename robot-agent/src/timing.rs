//! Control-period arithmetic: the agent's tick-valued parameters are written for the
//! default 5 Hz control period and rescaled once to the configured one
//! (`clock.control_period_s`).

/// The control period the tick-valued defaults are written for (s).
pub const DEFAULT_CONTROL_PERIOD_S: f64 = 0.2;

/// `ticks` of the default 5 Hz control period as ticks of `period_s` (the same duration
/// in seconds, at least 1; unchanged at 0.2 s or for a nonsensical period).
pub fn rescale_ticks(ticks: u64, period_s: f64) -> u64 {
    if !(period_s.is_finite() && period_s > 0.0) || period_s == DEFAULT_CONTROL_PERIOD_S {
        return ticks;
    }
    ((ticks as f64 * DEFAULT_CONTROL_PERIOD_S / period_s).round() as u64).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seconds_at_any_period() {
        assert_eq!(rescale_ticks(15, 0.2), 15);
        assert_eq!(rescale_ticks(15, 0.1), 30);
        assert_eq!(rescale_ticks(50, 0.5), 20);
        assert_eq!(rescale_ticks(1, 10.0), 1);
        assert_eq!(rescale_ticks(7, f64::NAN), 7);
        assert_eq!(rescale_ticks(7, -1.0), 7);
    }
}
