//! Small statistics shared across the crate (the reports of `eval`, `detect` and `bench`, the
//! skeleton's neighbour median).

/// The median of `values` (the mean of the two middle values for an even count), `None` for an
/// empty slice. Sorts `values` in place; NaNs sort last (`f64::total_cmp`), so filter them first
/// where they can occur.
pub fn median(values: &mut [f64]) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some(0.5 * (values[n / 2 - 1] + values[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn odd_even_and_empty() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&mut [-1.5]), Some(-1.5));
        assert_eq!(median(&mut []), None);
    }
}
