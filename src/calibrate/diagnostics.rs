//! Convergence diagnostics of several chains' draws of one quantity:
//! rank-normalised split-R̂ and bulk effective sample size (Vehtari,
//! Gelman, Simpson, Carpenter and Bürkner 2021, as Stan computes them).

/// The draws of all chains replaced by the normal scores of their ranks
/// (ties share the mean rank), chain by chain as given.
fn rank_normalised(chains: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut all: Vec<(f64, usize, usize)> = chains
        .iter()
        .enumerate()
        .flat_map(|(c, v)| v.iter().enumerate().map(move |(i, &x)| (x, c, i)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let s = all.len() as f64;
    let mut out: Vec<Vec<f64>> = chains.iter().map(|v| vec![0.0; v.len()]).collect();
    let mut k = 0;
    while k < all.len() {
        let mut j = k;
        while j + 1 < all.len() && all[j + 1].0 == all[k].0 {
            j += 1;
        }
        let rank = (k + j) as f64 / 2.0 + 1.0;
        let z = normal_quantile((rank - 0.375) / (s + 0.25));
        for &(_, c, i) in &all[k..=j] {
            out[c][i] = z;
        }
        k = j + 1;
    }
    out
}

/// The standard normal quantile (Acklam's rational approximation: relative
/// error below 1.2e-9 over (0, 1), far finer than ranks need).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Each chain split in two halves (the second half of an odd chain one shorter).
fn split(chains: &[Vec<f64>]) -> Vec<Vec<f64>> {
    chains
        .iter()
        .flat_map(|v| {
            let h = v.len() / 2;
            [v[..h].to_vec(), v[v.len() - h..].to_vec()]
        })
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn variance(v: &[f64]) -> f64 {
    let m = mean(v);
    v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() as f64 - 1.0)
}

/// Split-R̂ of chains of equal length (≥ 4 draws each).
fn split_rhat_of(chains: &[Vec<f64>]) -> f64 {
    let halves = split(chains);
    let n = halves[0].len() as f64;
    let means: Vec<f64> = halves.iter().map(|h| mean(h)).collect();
    let w = halves.iter().map(|h| variance(h)).sum::<f64>() / halves.len() as f64;
    let b = n * variance(&means);
    if w <= 0.0 {
        return if b <= 0.0 { 1.0 } else { f64::INFINITY };
    }
    (((n - 1.0) / n * w + b / n) / w).sqrt()
}

/// Rank-normalised split-R̂ (Vehtari et al. 2021, eq. 14): ≤ 1.01 when the
/// chains agree.
pub(crate) fn split_rhat(chains: &[Vec<f64>]) -> f64 {
    split_rhat_of(&rank_normalised(&split(chains)))
}

/// Bulk effective sample size: of the rank-normalised split chains, with
/// Geyer's initial monotone sequence of autocorrelation pairs.
pub(crate) fn bulk_ess(chains: &[Vec<f64>]) -> f64 {
    let halves = rank_normalised(&split(chains));
    let m = halves.len();
    let n = halves[0].len();
    if n < 4 {
        return 0.0;
    }
    let means: Vec<f64> = halves.iter().map(|h| mean(h)).collect();
    let w = halves.iter().map(|h| variance(h)).sum::<f64>() / m as f64;
    let var_plus = (n as f64 - 1.0) / n as f64 * w + variance(&means);
    if var_plus <= 0.0 {
        return (m * n) as f64;
    }
    // the chains' mean autocovariance at lag t
    let autocov = |t: usize| -> f64 {
        halves
            .iter()
            .zip(&means)
            .map(|(h, &mu)| {
                (0..n - t)
                    .map(|i| (h[i] - mu) * (h[i + t] - mu))
                    .sum::<f64>()
                    / n as f64
            })
            .sum::<f64>()
            / m as f64
    };
    let rho = |t: usize| 1.0 - (w - autocov(t)) / var_plus;
    let mut sum = 0.0;
    let mut previous = f64::INFINITY;
    let mut t = 0;
    while t + 1 < n {
        let pair = if t == 0 {
            1.0 + rho(1)
        } else {
            rho(t) + rho(t + 1)
        };
        if pair <= 0.0 {
            break;
        }
        let pair = pair.min(previous);
        sum += pair;
        previous = pair;
        t += 2;
    }
    let tau = (2.0 * sum - 1.0).max(1.0 / ((m * n) as f64).log10());
    (m * n) as f64 / tau
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn the_normal_quantile_inverts_the_normal_cdf() {
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.05, -1.644_853_626_951_472_2),
            (1e-6, -4.753_424_308_822_899),
        ] {
            assert!(
                (normal_quantile(p) - z).abs() < 1.2e-9 * z.abs() + 1e-12,
                "{p}: {}",
                normal_quantile(p)
            );
        }
    }

    fn ar1(phi: f64, n: usize, seed: u64, shift: f64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut x = 0.0;
        (0..n)
            .map(|_| {
                let e: f64 = StandardNormal.sample(&mut rng);
                x = phi * x + e;
                x + shift
            })
            .collect()
    }

    /// Independent draws: R̂ ≈ 1, ESS ≈ the draw count; AR(1) with φ: ESS ≈
    /// N (1 − φ)/(1 + φ); a shifted chain: R̂ well above 1.01.
    #[test]
    fn rhat_and_ess_match_known_chains() {
        let iid: Vec<Vec<f64>> = (0..4).map(|c| ar1(0.0, 2000, c, 0.0)).collect();
        assert!(split_rhat(&iid) < 1.005, "{}", split_rhat(&iid));
        let ess = bulk_ess(&iid);
        assert!((ess / 8000.0 - 1.0).abs() < 0.1, "{ess}");
        let sticky: Vec<Vec<f64>> = (0..4).map(|c| ar1(0.9, 4000, 10 + c, 0.0)).collect();
        let ess = bulk_ess(&sticky);
        let expected = 16000.0 * 0.1 / 1.9;
        assert!((ess / expected - 1.0).abs() < 0.25, "{ess} vs {expected}");
        let mut apart = iid.clone();
        apart[3] = ar1(0.0, 2000, 99, 1.0);
        assert!(split_rhat(&apart) > 1.05, "{}", split_rhat(&apart));
    }
}
