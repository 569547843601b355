//! What the hardware allows (issue 8): the time of one fused multiply–add
//! on this CPU, in AVX-512 (8 lanes) and AVX2 (4 lanes) registers, with 1
//! to 12 independent chains in flight. One chain gives the latency, enough
//! chains the throughput; the modal back end's kernels are made of such
//! chains (one per entry, over the rank terms or over `k`), so this is the
//! floor their FMA counts are measured against in `docs/performance.md`.
//!
//! ```text
//! cargo run --release -p ekf --example fma_rate
//! ```

use pulp::x86::{V3, V4};

const ITERATIONS: usize = 20_000_000;

/// `C` chains `x ← x a + b`, `ITERATIONS` times, in AVX-512 registers.
fn chains_avx512<const C: usize>(simd: V4) -> f64 {
    simd.vectorize(
        #[inline(always)]
        || {
            let f = simd.avx512f;
            let (a, b) = (f._mm512_set1_pd(0.999_999), f._mm512_set1_pd(1e-9));
            let mut acc = [f._mm512_set1_pd(1.0); C];
            for _ in 0..ITERATIONS {
                for x in acc.iter_mut() {
                    *x = f._mm512_fmadd_pd(*x, a, b);
                }
            }
            acc.iter().map(|&x| f._mm512_reduce_add_pd(x)).sum()
        },
    )
}

/// As [`chains_avx512`], in AVX2 registers.
fn chains_avx2<const C: usize>(simd: V3) -> f64 {
    simd.vectorize(
        #[inline(always)]
        || {
            let (a, b) = (simd.avx._mm256_set1_pd(0.999_999), simd.avx._mm256_set1_pd(1e-9));
            let mut acc = [simd.avx._mm256_set1_pd(1.0); C];
            for _ in 0..ITERATIONS {
                for x in acc.iter_mut() {
                    *x = simd.fma._mm256_fmadd_pd(*x, a, b);
                }
            }
            acc.iter()
                .map(|&x| pulp::bytemuck::cast::<_, [f64; 4]>(x).iter().sum::<f64>())
                .sum()
        },
    )
}

/// The fastest of 5 runs of `f`, in ns per FMA instruction.
fn time(chains: usize, f: impl Fn() -> f64) -> f64 {
    (0..5)
        .map(|_| {
            let t0 = std::time::Instant::now();
            std::hint::black_box(f());
            t0.elapsed().as_secs_f64() / (ITERATIONS * chains) as f64 * 1e9
        })
        .fold(f64::INFINITY, f64::min)
}

/// One line per `(chains, ns per FMA)` of `rows`, for registers of `lanes`.
fn print_rows(isa: &str, lanes: usize, rows: &[(usize, f64)]) {
    for &(c, ns) in rows {
        println!(
            "{isa:6} ({lanes} lanes), {c:2} chains: {ns:.3} ns, {:.1} FMA lanes per ns",
            lanes as f64 / ns
        );
    }
}

fn main() {
    println!("ns per FMA instruction (fastest of 5 runs of {ITERATIONS} iterations)");
    if let Some(simd) = V4::try_new() {
        let rows = [
            (1, time(1, || chains_avx512::<1>(simd))),
            (4, time(4, || chains_avx512::<4>(simd))),
            (8, time(8, || chains_avx512::<8>(simd))),
            (12, time(12, || chains_avx512::<12>(simd))),
        ];
        print_rows("avx512", 8, &rows);
    } else {
        println!("avx512: not on this CPU");
    }
    if let Some(simd) = V3::try_new() {
        let rows = [
            (1, time(1, || chains_avx2::<1>(simd))),
            (8, time(8, || chains_avx2::<8>(simd))),
            (12, time(12, || chains_avx2::<12>(simd))),
        ];
        print_rows("avx2", 4, &rows);
    } else {
        println!("avx2: not on this CPU");
    }
}
