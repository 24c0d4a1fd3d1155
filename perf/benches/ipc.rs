//! The frame hop, publish -> event-woken subscriber, iceoryx2 (zero-copy) side by side
//! with a unix-domain socket carrying the same bytes, at 640x480, 1920x1080, 3840x2160
//! RGB8. Criterion times the hops (iter_custom sums the measured one-way latencies);
//! every single hop also goes into an HDR histogram, from which the median and p99
//! are printed at the end with the bars they are held to.

use criterion::{criterion_group, BenchmarkId, Criterion};
use hdrhistogram::Histogram;
use perf::hop::{Hop, IceoryxHop, SocketHop, FRAME_SIZES};
use perf::latency::{new_histogram, record};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::time::Duration;

thread_local! {
    /// (size index, transport) -> every hop measured.
    static HOPS: RefCell<BTreeMap<(usize, &'static str), Histogram<u64>>> = const { RefCell::new(BTreeMap::new()) };
}

fn run_hops(hop: &mut dyn Hop, iters: u64, key: (usize, &'static str)) -> Duration {
    let mut total = 0u64;
    HOPS.with(|m| {
        let mut m = m.borrow_mut();
        let h = m.entry(key).or_insert_with(new_histogram);
        for _ in 0..iters {
            match hop.hop() {
                Ok(ns) => {
                    record(h, ns);
                    total += ns;
                }
                Err(e) => panic!("hop failed: {e:#}"),
            }
        }
    });
    Duration::from_nanos(total)
}

fn bench_hops(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame_hop");
    g.sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for (i, (label, size)) in FRAME_SIZES.into_iter().enumerate() {
        let mut ice = IceoryxHop::new(&format!("bench{size}"), size).expect("iceoryx2 hop");
        let mut sock = SocketHop::new(size).expect("socket hop");
        g.throughput(criterion::Throughput::Bytes(size as u64));
        g.bench_function(BenchmarkId::new("iceoryx2_event", label), |b| {
            b.iter_custom(|iters| run_hops(&mut ice, iters, (i, "iceoryx2")))
        });
        g.bench_function(BenchmarkId::new("uds_copy", label), |b| {
            b.iter_custom(|iters| run_hops(&mut sock, iters, (i, "uds-copy")))
        });
    }
    g.finish();
}

/// The median/p99 table, and the bars: iceoryx2 p99 < 100 us at every size, flat from
/// the smallest to the largest frame, and >= 20x lower than the socket at 4K.
fn print_summary() {
    HOPS.with(|m| {
        let m = m.borrow();
        let us = |v: u64| v as f64 / 1e3;
        println!(
            "\nframe hop, every hop measured (one-way, publish -> subscriber holds the frame):"
        );
        println!(
            "{:<12} {:>10} {:>8} {:>12} {:>12} {:>12}",
            "frame", "transport", "hops", "median us", "p99 us", "max us"
        );
        for ((i, name), h) in m.iter() {
            println!(
                "{:<12} {:>10} {:>8} {:>12.1} {:>12.1} {:>12.1}",
                FRAME_SIZES[*i].0,
                name,
                h.len(),
                us(h.value_at_quantile(0.5)),
                us(h.value_at_quantile(0.99)),
                us(h.max())
            );
        }
        let p = |i: usize, t: &'static str, q: f64| {
            m.get(&(i, t)).map(|h| h.value_at_quantile(q) as f64)
        };
        let last = FRAME_SIZES.len() - 1;
        let worst_p99 = (0..=last)
            .filter_map(|i| p(i, "iceoryx2", 0.99))
            .fold(0.0, f64::max);
        println!(
            "bar: iceoryx2 p99 < 100 us at every size: worst {:.1} us -> {}",
            worst_p99 / 1e3,
            if worst_p99 < 100_000.0 {
                "PASS"
            } else {
                "FAIL"
            }
        );
        if let (Some(small), Some(big)) = (p(0, "iceoryx2", 0.5), p(last, "iceoryx2", 0.5)) {
            let ratio = big / small;
            println!(
                "bar: flat from {} to {}: median ratio {ratio:.2} -> {}",
                FRAME_SIZES[0].0,
                FRAME_SIZES[last].0,
                if ratio < 2.0 { "PASS" } else { "FAIL" }
            );
        }
        if let (Some(ice), Some(sock)) = (p(last, "iceoryx2", 0.5), p(last, "uds-copy", 0.5)) {
            let ratio = sock / ice;
            println!(
                "bar: {} socket / iceoryx2 median >= 20x: {ratio:.0}x -> {}",
                FRAME_SIZES[last].0,
                if ratio >= 20.0 { "PASS" } else { "FAIL" }
            );
        }
    });
}

criterion_group!(benches, bench_hops);

fn main() {
    // Criterion draws its report with plotters, whose `ab_glyph` text (enabled by this
    // crate) needs a registered font.
    if let Err(e) = perf::plot::register_font() {
        eprintln!("criterion plots will fail: {e}");
    }
    println!(
        "receivers: {}",
        if perf::hop::receivers_realtime() {
            "SCHED_FIFO"
        } else {
            "normal scheduling (SCHED_FIFO refused)"
        }
    );
    benches();
    Criterion::default().configure_from_args().final_summary();
    print_summary();
}
