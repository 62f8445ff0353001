//! A user-supplied PNG can replace the procedural wall content (issue #4, item 3).

use std::sync::Arc;

use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::world::WallImage;
use fastslow::sim::{SimConfig, SimError, Simulator, WorldSource};

fn write_png(path: &std::path::Path, w: u32, h: u32, pixel: impl Fn(u32, u32) -> u8) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().unwrap();
    let data: Vec<u8> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| pixel(x, y))
        .collect();
    writer.write_image_data(&data).unwrap();
}

#[test]
fn png_walls_drive_the_simulation() {
    let dir = std::env::temp_dir().join(format!("fastslow-sim-image-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("stripes.png");
    // Vertical stripes of uneven width: a wall of alternating dark and light panels.
    write_png(
        &path,
        256,
        64,
        |x, _| if (x * x / 37) % 2 == 0 { 40 } else { 220 },
    );
    let image = Arc::new(WallImage::load_png(&path).unwrap());
    assert_eq!((image.width, image.height), (256, 64));
    assert!(image.luminance.iter().all(|&v| (0.0..=1.0).contains(&v)));
    let cfg = SimConfig {
        world: WorldSource::Image(image.clone()),
        route_length_m: 20.0,
        start_m: 2.0,
        speed_profile: SpeedProfile::Constant,
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(cfg.clone()).unwrap();
    let mut events = Vec::new();
    sim.run_until(200_000, &mut events);
    assert!(events.len() > 20_000, "{} events", events.len());
    // A plain grey wall gives far fewer events than the striped one.
    let grey = dir.join("grey.png");
    write_png(&grey, 64, 64, |_, _| 128);
    let plain = SimConfig {
        world: WorldSource::Image(Arc::new(WallImage::load_png(&grey).unwrap())),
        ..cfg
    };
    let mut flat = Vec::new();
    Simulator::new(plain).unwrap().run_until(200_000, &mut flat);
    assert!(
        flat.len() * 2 < events.len(),
        "grey {} striped {}",
        flat.len(),
        events.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_images_are_refused_with_the_file_name() {
    let dir = std::env::temp_dir().join(format!("fastslow-sim-badimage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("not-a.png");
    std::fs::write(&path, b"definitely not a png").unwrap();
    let err = WallImage::load_png(&path).unwrap_err();
    assert!(matches!(err, SimError::Image { .. }));
    assert!(err.to_string().contains("not-a.png"), "{err}");
    let missing = WallImage::load_png(&dir.join("missing.png")).unwrap_err();
    assert!(missing.to_string().contains("missing.png"), "{missing}");
    std::fs::remove_dir_all(&dir).ok();
}
