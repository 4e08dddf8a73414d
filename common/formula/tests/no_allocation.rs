//! The point evaluation the integrator calls at every stage allocates nothing: counted by a
//! global allocator that wraps the system's (this test binary only, one test, so no other thread
//! allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System as SystemAllocator};
use std::sync::atomic::{AtomicUsize, Ordering};

use etic_formula::System;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { SystemAllocator.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { SystemAllocator.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn evaluating_f_g_and_the_jacobian_allocates_nothing() {
    let s = System::parse(
        &[
            "-x1 + 1.25*sat(x1) - 3.2*sat(x2) - 3.2*sat(x3)",
            "x1*(28 - x3) - x2 + sin(t)*tanh(x2)",
            "x1*x2 - 8/3*x3 + min(x1, abs(x2))^2",
        ],
        &[
            "-x1 - 0.4*cos(pi*t)*x3",
            "-(1 + 0.4*sin(pi*t))*x2",
            "-0.4*sin(2*t)*x1 - x3",
        ],
    )
    .unwrap();
    let (mut f, mut g, mut j) = (s.f_evaluator(), s.g_evaluator(), s.jf_evaluator());
    let (mut dx, mut u, mut jac) = ([0.0; 3], [0.0; 3], [0.0; 9]);
    let mut x = [0.1, 0.2, -0.1];
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..10_000 {
        let t = k as f64 * 1e-3;
        f.eval(t, &x, &mut dx);
        g.eval(t, &x, &mut u);
        j.eval(t, &x, &mut jac);
        for i in 0..3 {
            x[i] += 1e-4 * dx[i];
        }
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations during 30 000 evaluations");
    assert!(x.iter().all(|v| v.is_finite()));
}
