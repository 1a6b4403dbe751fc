//! The control step allocates nothing: counted with a global allocator.

use navone_controller::follow::test_room;
use navone_controller::{ControllerConfig, Dwa};
use navone_runtime::alloc_count::{allocations, CountingAllocator};
use navone_runtime::unicycle::UnicycleState;
#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn control_step_allocates_nothing() {
    let mut dwa = Dwa::new(ControllerConfig::default());
    dwa.set_map(&test_room());
    dwa.set_plan(&[[1.0, 0.0, 6.5], [3.75, 0.0, 6.5], [3.75, 0.0, 1.5]], 0.0);
    let mut s = UnicycleState {
        x: 1.0,
        z: 6.5,
        yaw: 0.3,
    };
    let before = allocations();
    let mut searched = 0;
    for k in 0..200 {
        let t = k as f64 * 0.05;
        dwa.update_pose(s, t);
        dwa.touch_plan(t);
        let out = dwa.step(t);
        searched += usize::from(out.arcs > 0);
        s = s.step(out.cmd.v, out.cmd.w, 0.05);
    }
    assert_eq!(allocations() - before, 0);
    assert!(searched > 50);
}
