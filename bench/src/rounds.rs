//! Figures over the rounds (or repeats) of one invocation: a median only where there are at
//! least three values to take the middle of, a maximum that is the largest of all, and the
//! words that say which.

/// The middle value of at least three (the mean of the middle two for an even count), the
/// mean of one or two, 0 for none.
pub fn middle(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n < 3 {
        v.iter().sum::<f64>() / n as f64
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The largest value (0 for none).
pub fn largest(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, f64::max)
}

/// What [`middle`] of `n` values is: "medians over the 5 rounds", "means over the 2 rounds",
/// "the one round".
pub fn middle_words(n: usize, what: &str) -> String {
    match n {
        0 | 1 => format!("the one {what}"),
        2 => format!("means over the 2 {what}s"),
        n => format!("medians over the {n} {what}s"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_median_needs_three_values_and_the_largest_is_the_largest() {
        assert_eq!(middle(vec![5.0, 1.0, 3.0]), 3.0);
        assert_eq!(middle(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(middle(vec![1.0, 4.0]), 2.5);
        assert_eq!(middle(vec![7.0]), 7.0);
        assert_eq!(middle(vec![]), 0.0);
        assert_eq!(largest([3.0, 9.0, 1.0]), 9.0);
        assert_eq!(middle_words(3, "round"), "medians over the 3 rounds");
        assert_eq!(middle_words(2, "round"), "means over the 2 rounds");
        assert_eq!(middle_words(1, "repeat"), "the one repeat");
    }
}
