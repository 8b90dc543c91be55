//! Checks of settings: each names the first setting that cannot work, so a user can fix it.

/// "NAME must be a positive number, got V" for the first of `settings` that is not a finite
/// number above 0.
pub(crate) fn first_not_positive(settings: &[(&str, f64)]) -> Option<String> {
    settings
        .iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0))
        .map(|(name, v)| format!("{name} must be a positive number, got {v}"))
}

/// "NAME must be a finite number ≥ 0, got V" for the first of `settings` that is not.
pub(crate) fn first_negative(settings: &[(&str, f64)]) -> Option<String> {
    settings
        .iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
        .map(|(name, v)| format!("{name} must be a finite number ≥ 0, got {v}"))
}
