//! The steady-state step allocates nothing: the solver keeps its scratch across steps;
//! and what it keeps is small.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_steps_do_not_allocate() {
    let scene = fountain::config::load_scene("config/small.toml")
        .unwrap()
        .sim;
    let mut world = fountain::sim::World::new(scene).unwrap();
    let mut frame = fountain::frame::Frame::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        // Warm up: neighbour lists grow to their working size.
        for _ in 0..20 {
            world.step();
            frame.capture(&world);
        }
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..10 {
            world.step();
            frame.capture(&world);
        }
        let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(during, 0, "{during} allocations in 10 steady-state steps");
    });
}

/// The solver keeps at most 512 B a particle (issue 15's budget: half of the 1 KB it
/// took when each constraint iteration stored 20 B of terms per neighbour pair), measured
/// where neighbours are most numerous: a deep block of water, settled, every particle
/// with a full kernel's neighbours but those at the walls.
#[test]
fn the_solver_keeps_at_most_512_bytes_a_particle() {
    let mut scene = fountain::config::load_scene("config/small.toml")
        .unwrap()
        .sim;
    scene.fluid.blocks.truncate(1);
    scene.fluid.blocks[0].max[2] = 1.6; // 20 × 20 × 16 = 6,400 particles
    let mut world = fountain::sim::World::new(scene).unwrap();
    for _ in 0..20 {
        world.step();
    }
    let n = world.len();
    let neighbours = world.diagnostics().neighbour_pairs as f64 / n as f64;
    let per = world.buffer_bytes() as f64 / n as f64;
    // The state alone (position, velocity, predicted position: 16 B each) is 48 B, and
    // each neighbour is a 4-byte index: a count below that would miss buffers.
    assert!(
        neighbours > 20.0,
        "{neighbours} neighbours a particle: not a deep block"
    );
    assert!(
        per >= 48.0 + 4.0 * neighbours,
        "{per:.0} B a particle counts too little"
    );
    assert!(
        per <= 512.0,
        "{per:.0} B a particle, {neighbours:.1} neighbours each"
    );
}
