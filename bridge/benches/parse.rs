//! Parser throughput. Bars: >= 1 M Vicon items/s, >= 200 k NMEA sentences/s on
//! one core. Criterion prints the median time and the element throughput
//! (items/s, sentences/s) of each benchmark.

use std::hint::black_box;
use std::time::{Duration, Instant};

use bridge::nmea::NmeaFixBuilder;
use bridge::vicon::{self, ObjectName, ViconFrame, ViconObject};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn sentence(body: &str) -> Vec<u8> {
    let x = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{x:02X}\r\n").into_bytes()
}

/// Median and p99 of per-batch time, as elements per second (criterion prints
/// the mean; the bars are judged on these).
fn report(name: &str, elements_per_call: u64, mut f: impl FnMut()) {
    const BATCH: u32 = 1000;
    let mut ns: Vec<f64> = (0..1000)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..BATCH {
                f();
            }
            t.elapsed().as_nanos() as f64 / f64::from(BATCH)
        })
        .collect();
    ns.sort_by(f64::total_cmp);
    let (med, p99) = (ns[ns.len() / 2], ns[ns.len() * 99 / 100]);
    let per_s = |t: f64| elements_per_call as f64 / t * 1e9;
    println!(
        "{name}: per call median {med:.1} ns, p99 {p99:.1} ns; median {:.2} M elements/s, p99-slow {:.2} M elements/s",
        per_s(med) / 1e6,
        per_s(p99) / 1e6
    );
}

fn bench(c: &mut Criterion) {
    let objs = [
        ViconObject {
            name: ObjectName::new("drone").unwrap(),
            translation_mm: [1234.5, -210.25, 880.0],
            euler_xyz_rad: [0.01, -0.02, 1.3],
        },
        ViconObject {
            name: ObjectName::new("carrier").unwrap(),
            translation_mm: [100.0, 200.0, 50.0],
            euler_xyz_rad: [0.0, 0.0, -0.4],
        },
    ];
    let mut dg = Vec::new();
    vicon::encode(42, &objs, 0, &mut dg).unwrap();
    let mut g = c.benchmark_group("vicon");
    g.measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(2));
    let mut frame = ViconFrame::default();
    g.bench_function("decode_2_items", |b| {
        b.iter(|| {
            vicon::decode_into(black_box(&dg), &mut frame).unwrap();
            black_box(&frame);
        })
    });
    g.bench_function("decode_2_items_with_rotation", |b| {
        b.iter(|| {
            vicon::decode_into(black_box(&dg), &mut frame).unwrap();
            for o in &frame.objects {
                black_box(o.quaternion());
            }
        })
    });
    g.finish();
    report("vicon decode_2_items (items/s)", 2, || {
        vicon::decode_into(black_box(&dg), &mut frame).unwrap();
        black_box(&frame);
    });

    let lines = [
        sentence("GPGGA,123519.00,4807.038,N,01131.000,E,4,08,0.9,545.4,M,46.9,M,,"),
        sentence("GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W"),
        sentence("GPGST,123519.00,0.006,0.023,0.020,273.6,0.023,0.020,0.031"),
    ];
    let mut g = c.benchmark_group("nmea");
    g.measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(3));
    let mut builder = NmeaFixBuilder::new();
    g.bench_function("gga_rmc_gst", |b| {
        b.iter(|| {
            for l in &lines {
                black_box(builder.push(black_box(l)).unwrap());
            }
        })
    });
    g.finish();
    report("nmea gga_rmc_gst (sentences/s)", 3, || {
        for l in &lines {
            black_box(builder.push(black_box(l)).unwrap());
        }
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
