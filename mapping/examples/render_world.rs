//! Renders a procedural world: `cargo run -p aim-mapping --example render_world -- medium 3 out.png`
use aim_mapping::generator::{generate, GeneratorConfig, SizeClass};
use aim_mapping::render::Canvas;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let class: SizeClass = args.get(1).map_or("medium", String::as_str).parse()?;
    let seed: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let out = args.get(3).map_or("world.png", String::as_str);
    let world = generate(&GeneratorConfig::default(), class, seed)?;
    println!("{class} seed {seed}: {:.1} m2 free", world.free_area_m2);
    Canvas::from_grid(&world.grid, 2).save_png(std::path::Path::new(out))?;
    Ok(())
}
