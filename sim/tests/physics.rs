//! Physics sanity: pair forces cancel, momentum holds, deformation relaxes, and the
//! integrators' stability matches what the thesis's weakness and our fix predict.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springlock_sim::{
    Bracing, Fixed, Lattice, LatticeNodes, Mobility, Pipeline, Scalar, Simulation, SpringForces,
    SpringParams, Vec3, World,
};

/// A unit-mass lattice with stiffness `k` and damping `s`, every node set moving at random,
/// and (if `nudge`) moved off its rest position at random.
fn shaken_lattice<S: Scalar>(
    dims: [u32; 3],
    bracing: Bracing,
    (k, s): (f64, f64),
    dt: f64,
    nudge: bool,
) -> (World<S>, LatticeNodes) {
    let mut rng = ChaCha8Rng::seed_from_u64(dims.iter().map(|&d| u64::from(d)).product());
    let mut world = World::new(S::from_f64(dt)).unwrap();
    let springs = SpringParams::new(S::from_f64(k), S::from_f64(s));
    let lattice = world
        .add_lattice(&Lattice::new(dims, S::ONE, S::ONE, springs).braced(bracing))
        .unwrap();
    for &n in lattice.nodes() {
        let mut r = || rng.random_range(-0.1..0.1);
        let offset = Vec3::from_f64(r(), r(), r());
        if nudge {
            world
                .set_position(n, world.position(n).unwrap() + offset)
                .unwrap();
        }
        world
            .set_velocity(n, Vec3::from_f64(r(), r(), r()))
            .unwrap();
    }
    (world, lattice)
}

/// Kinetic energy in f64 from the exact state, safe even once a fixed world has blown up.
fn energy<S: Scalar>(w: &World<S>) -> f64 {
    let n = w.nodes();
    n.velocities()
        .iter()
        .zip(n.masses())
        .map(|(v, m)| {
            let [x, y, z] = v.to_f64();
            0.5 * m.to_f64() * (x * x + y * y + z * z)
        })
        .sum()
}

#[test]
fn internal_spring_forces_sum_to_exactly_zero() {
    for size in 2..8 {
        let dims = [size, 4, 3];
        let (world, _) = shaken_lattice::<Fixed>(dims, Bracing::Both, (800.0, 3.0), 0.01, true);
        let pipeline = Pipeline::from_effects(vec![Box::new(SpringForces)]).unwrap();
        let mut sim = Simulation::new(world, pipeline).unwrap();
        sim.step();
        let n = sim.world().nodes();
        assert!(
            n.forces().iter().any(|f| *f != Vec3::ZERO),
            "the test needs real forces"
        );
        assert_eq!(sim.world().total_force(), Vec3::ZERO, "{dims:?}");
    }
}

#[test]
fn a_free_lattice_keeps_its_momentum_to_the_rounding_of_its_nodes() {
    let (world, lattice) =
        shaken_lattice::<Fixed>([4, 4, 4], Bracing::Both, (500.0, 2.0), 1.0 / 60.0, true);
    let nodes = lattice.nodes().len() as i64;
    let mut sim = Simulation::standard(world, Vec3::ZERO).unwrap();
    let mut p = sim.world().momentum();
    for _ in 0..300 {
        sim.step();
        let next = sim.world().momentum();
        // Forces cancel exactly; what remains is one floor rounding of F·dt/m per node and
        // component (masses are 1, so each is below one ulp).
        for (a, b) in [(p.x, next.x), (p.y, next.y), (p.z, next.z)] {
            assert!(
                (b - a).abs().to_bits() <= nodes,
                "momentum moved {} ulps",
                (b - a).to_bits()
            );
        }
        p = next;
    }
}

#[test]
fn a_compressed_lattice_returns_to_its_rest_shape() {
    let mut world = World::<Fixed>::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(500), Fixed::from_int(5));
    let lattice = world
        .add_lattice(&Lattice::new([4, 4, 4], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    for &n in lattice.nodes() {
        let p = world.position(n).unwrap();
        world
            .set_position(n, Vec3::new(p.x, p.y * Fixed::from_ratio(7, 10), p.z))
            .unwrap();
    }
    let squeezed = world.mean_abs_strain().to_f64();
    assert!(squeezed > 0.05, "compressed by 30%: strain {squeezed}");
    let mut sim = Simulation::standard(world, Vec3::ZERO).unwrap();
    sim.run(900);
    let relaxed = sim.world().mean_abs_strain().to_f64();
    assert!(
        relaxed < 1e-3,
        "strain {squeezed} relaxed only to {relaxed}"
    );
    assert!(sim.world().deformation().to_f64().abs() < 1e-3);
}

/// Peak kinetic energy over 2000 steps relative to the start, for `dt = x / sqrt(k/m)`.
fn energy_growth(bracing: Bracing, x: f64, pipeline: fn(Vec3<Fixed>) -> Pipeline<Fixed>) -> f64 {
    let dt = x / 1000f64.sqrt();
    let (world, _) = shaken_lattice::<Fixed>([4, 4, 4], bracing, (1000.0, 0.0), dt, false);
    let mut sim = Simulation::new(world, pipeline(Vec3::ZERO)).unwrap();
    let start = energy(sim.world());
    let mut peak = start;
    for _ in 0..2000 {
        sim.step();
        peak = peak.max(energy(sim.world()));
    }
    peak / start
}

/// Measured: symplectic Euler holds up to dt·sqrt(k/m) = 0.6 with face bracing and 0.5 with
/// face and body bracing (the stiffest lattice modes are about 3.3 and 4 times sqrt(k/m)),
/// and blows up from 0.7 and 0.6. Explicit Euler gains energy at every step size.
#[test]
fn explicit_euler_blows_up_where_symplectic_euler_holds() {
    for bracing in [Bracing::FaceDiagonals, Bracing::Both] {
        let symplectic = energy_growth(bracing, 0.4, Pipeline::standard);
        let explicit = energy_growth(bracing, 0.4, Pipeline::thesis);
        assert!(
            symplectic < 1.2,
            "{bracing:?}: symplectic energy grew {symplectic}x"
        );
        assert!(
            explicit > 1e6,
            "{bracing:?}: explicit energy grew only {explicit}x"
        );
    }
}

#[test]
fn symplectic_euler_has_a_stability_limit_too() {
    assert!(energy_growth(Bracing::FaceDiagonals, 0.6, Pipeline::standard) < 1.5);
    assert!(energy_growth(Bracing::FaceDiagonals, 0.7, Pipeline::standard) > 1e6);
    assert!(energy_growth(Bracing::Both, 0.5, Pipeline::standard) < 1.5);
    assert!(energy_growth(Bracing::Both, 0.6, Pipeline::standard) > 1e6);
}

#[test]
fn gravity_pulls_only_dynamic_nodes_and_forces_move_only_finite_masses() {
    let mut world = World::<Fixed>::new(Fixed::from_ratio(1, 4)).unwrap();
    let scripted = Vec3::from_int(1, 0, 0);
    let nodes: Vec<_> = Mobility::ALL
        .into_iter()
        .map(|mobility| {
            let s = world.add_structure().unwrap();
            let mut node = springlock_sim::Node::new(Vec3::ZERO, Fixed::from_int(2));
            node.mobility = mobility;
            if mobility == Mobility::Kinematic {
                node.vel = scripted;
            }
            world.add_node(s, node).unwrap()
        })
        .collect();
    let mut sim = Simulation::standard(world, Vec3::from_int(0, 0, -8)).unwrap();
    for &n in &nodes {
        // A push of 4 N on 2 kg for a quarter second: 0.5 m/s, if anything moves the node.
        sim.world_mut()
            .apply_force(n, Vec3::from_int(0, 4, 0))
            .unwrap();
    }
    sim.step();
    let velocity = |i: usize| sim.world().velocity(nodes[i]).unwrap();
    let half = Fixed::from_ratio(1, 2);
    assert_eq!(
        velocity(0),
        Vec3::new(Fixed::ZERO, half, Fixed::from_int(-2))
    );
    assert_eq!(velocity(1), Vec3::new(Fixed::ZERO, half, Fixed::ZERO));
    assert_eq!(velocity(2), Vec3::ZERO);
    assert_eq!(velocity(3), scripted);
    let kinematic = sim.world().position(nodes[3]).unwrap();
    assert_eq!(
        kinematic,
        Vec3::new(Fixed::from_ratio(1, 4), Fixed::ZERO, Fixed::ZERO)
    );
}

#[test]
fn explicit_euler_moves_with_the_old_velocity_symplectic_with_the_new() {
    let run = |pipeline: Pipeline<Fixed>| {
        let mut world = World::<Fixed>::new(Fixed::ONE).unwrap();
        let s = world.add_structure().unwrap();
        let mut node = springlock_sim::Node::new(Vec3::ZERO, Fixed::ONE);
        node.vel = Vec3::from_int(1, 0, 0);
        let n = world.add_node(s, node).unwrap();
        let mut sim = Simulation::new(world, pipeline).unwrap();
        sim.world_mut()
            .apply_force(n, Vec3::from_int(2, 0, 0))
            .unwrap();
        sim.step();
        (
            sim.world().position(n).unwrap().x,
            sim.world().velocity(n).unwrap().x,
        )
    };
    assert_eq!(
        run(Pipeline::thesis(Vec3::ZERO)),
        (Fixed::from_int(1), Fixed::from_int(3))
    );
    assert_eq!(
        run(Pipeline::standard(Vec3::ZERO)),
        (Fixed::from_int(3), Fixed::from_int(3))
    );
}
