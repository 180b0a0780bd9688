//! Competence, progress and interest (paper, section 3.3.2).
//!
//! competence(omega) = -min(d(omega, nearest reached outcome of its space), d_thres), and
//! -d_thres when the space holds nothing. Progress is the competence after an episode minus the
//! competence before; interest(omega, sigma) = progress / K(sigma).

/// Competence from the distance to the nearest reached outcome (`None`: nothing reached).
pub fn competence(nearest: Option<f64>, d_thres: f64) -> f64 {
    -nearest.map_or(d_thres, |d| d.min(d_thres))
}

/// Interest of an outcome for a strategy of cost `cost`.
pub fn interest(before: f64, after: f64, cost: f64) -> f64 {
    (after - before) / cost
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaching_a_new_space_is_the_largest_progress() {
        let before = competence(None, 5.0);
        assert_eq!(before, -5.0);
        assert_eq!(interest(before, competence(Some(0.0), 5.0), 1.0), 5.0);
        assert_eq!(interest(before, competence(Some(0.0), 5.0), 10.0), 0.5);
        assert_eq!(competence(Some(7.0), 5.0), -5.0);
    }
}
