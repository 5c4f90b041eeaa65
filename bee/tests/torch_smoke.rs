//! Smoke check of libtorch through tch: a small network learns a fixed batch with Adam.

use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

#[test]
fn adam_steps_reduce_the_loss_on_a_fixed_batch() {
    tch::manual_seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let root = vs.root();
    let net = nn::seq()
        .add(nn::linear(&root / "l1", 8, 32, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::linear(&root / "l2", 32, 1, Default::default()));
    let x = Tensor::randn([64, 8], (Kind::Float, Device::Cpu));
    // A target the network can fit: a fixed nonlinear function of the inputs.
    let y = (x.narrow(1, 0, 1) * 2.0 - x.narrow(1, 1, 1)).tanh();
    let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
    let loss_of = |net: &dyn Module| net.forward(&x).mse_loss(&y, tch::Reduction::Mean);
    let first = f64::try_from(loss_of(&net)).unwrap();
    for _ in 0..50 {
        let loss = loss_of(&net);
        opt.backward_step(&loss);
    }
    let last = f64::try_from(loss_of(&net)).unwrap();
    assert!(
        last < first * 0.5,
        "loss did not fall enough: {first} -> {last}"
    );
}

#[test]
fn cuda_request_without_a_gpu_is_refused_clearly() {
    if tch::Cuda::is_available() {
        assert_eq!(
            bee::select_device(bee::DeviceKind::Cuda).unwrap(),
            Device::Cuda(0)
        );
    } else {
        let err = bee::select_device(bee::DeviceKind::Cuda)
            .unwrap_err()
            .to_string();
        assert!(err.contains("scripts/setup.sh --gpu"), "{err}");
    }
}
