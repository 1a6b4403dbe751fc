//! Every kernel against candle's own ops, in value and gradient.

use super::*;
use crate::model::max_diff;
use candle_core::{DType, Device, Result, Tensor, Var, D};

fn randn(shape: &[usize]) -> Var {
    Var::randn(0f32, 1.5, shape, &Device::Cpu).unwrap()
}

#[test]
fn exp_and_erf_match_the_library_functions() {
    for i in -4000..=4000 {
        let x = i as f32 * 0.01;
        let e = (x as f64).exp();
        // The f32 range reduction x·log₂e loses about |x| ulps of relative accuracy.
        let tolerance = 3e-7 * (x.abs() as f64).max(1.0);
        assert!(((exp_f32(x) as f64 - e) / e).abs() < tolerance, "exp({x})");
        let erf = erf_f32(x) as f64;
        let reference = candle_core::cpu::erf::erf_f64(x as f64);
        assert!((erf - reference).abs() < 3e-7, "erf({x})");
    }
}

#[test]
fn gelu_and_softmax_match_candle_with_their_gradients() {
    let x = randn(&[3, 5, 70]);
    type Op = fn(&Tensor) -> Result<Tensor>;
    let ops: [(Op, Op); 2] = [
        (gelu_erf, |t| t.gelu_erf()),
        (softmax_last_dim, |t| candle_nn::ops::softmax(t, D::Minus1)),
    ];
    for (fast, reference) in ops {
        let w = Tensor::randn(0f32, 1.0, (3, 5, 70), &Device::Cpu).unwrap();
        let a = fast(x.as_tensor()).unwrap();
        let b = reference(x.as_tensor()).unwrap();
        assert!(max_diff(&a, &b) < 1e-6);
        let ga = (a * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gb = (b * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let (ga, gb) = (ga.get(&x).unwrap(), gb.get(&x).unwrap());
        assert!(max_diff(ga, gb) < 1e-5);
    }
}

#[test]
fn convolution_matches_candle_in_value_and_both_gradients() {
    for (c_in, c_out, k) in [(3, 2, 3), (1, 1, 3), (4, 5, 1), (2, 3, 5)] {
        let x = randn(&[2, c_in, 9, 11]);
        let w = randn(&[c_out, c_in, k, k]);
        let a = conv_same(x.as_tensor(), w.as_tensor()).unwrap();
        let b = x.as_tensor().conv2d(w.as_tensor(), k / 2, 1, 1, 1).unwrap();
        assert!(max_diff(&a, &b) < 1e-4);
        let m = Tensor::randn(0f32, 1.0, a.shape(), &Device::Cpu).unwrap();
        let ga = (a * &m).unwrap().sum_all().unwrap().backward().unwrap();
        let gb = (b * &m).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&x, &w] {
            assert!(max_diff(ga.get(v).unwrap(), gb.get(v).unwrap()) < 1e-3);
        }
    }
}

/// Value and the gradients of every input of `fast` against `reference`.
fn check_grads(
    inputs: &[&Var],
    fast: &dyn Fn() -> Result<Tensor>,
    reference: &dyn Fn() -> Result<Tensor>,
    tolerance: f32,
) {
    let (a, b) = (fast().unwrap(), reference().unwrap());
    assert!(
        max_diff(&a, &b) < tolerance,
        "values differ by {}",
        max_diff(&a, &b)
    );
    let m = Tensor::randn(0f32, 1.0, a.shape(), &Device::Cpu).unwrap();
    let ga = (a * &m).unwrap().sum_all().unwrap().backward().unwrap();
    let gb = (b * &m).unwrap().sum_all().unwrap().backward().unwrap();
    for (i, v) in inputs.iter().enumerate() {
        let d = max_diff(ga.get(v).unwrap(), gb.get(v).unwrap());
        assert!(d < tolerance, "gradient of input {i} differs by {d}");
    }
}

#[test]
fn broadcasts_layer_norm_batch_norm_and_attention_match_candle() {
    let y = randn(&[3, 4, 6]);
    let rows = randn(&[4, 6]);
    let channels = randn(&[4]);
    let y4 = randn(&[2, 4, 3, 5]);
    check_grads(
        &[&y, &rows],
        &|| add_rows(y.as_tensor(), rows.as_tensor()),
        &|| y.as_tensor().broadcast_add(rows.as_tensor()),
        1e-5,
    );
    check_grads(
        &[&y, &rows],
        &|| mul_rows(y.as_tensor(), rows.as_tensor()),
        &|| y.as_tensor().broadcast_mul(rows.as_tensor()),
        1e-5,
    );
    check_grads(
        &[&y4, &channels],
        &|| add_channels(y4.as_tensor(), channels.as_tensor()),
        &|| {
            y4.as_tensor()
                .broadcast_add(&channels.as_tensor().reshape((1, 4, 1, 1))?)
        },
        1e-5,
    );
    let (w, b) = (randn(&[6]), randn(&[6]));
    check_grads(
        &[&y, &w, &b],
        &|| layer_norm(y.as_tensor(), w.as_tensor(), b.as_tensor(), 1e-6),
        &|| candle_nn::ops::layer_norm_slow(y.as_tensor(), w.as_tensor(), b.as_tensor(), 1e-6),
        1e-4,
    );
    let (bw, bb) = (randn(&[4]), randn(&[4]));
    check_grads(
        &[&y4, &bw, &bb],
        &|| Ok(batch_norm_train(y4.as_tensor(), bw.as_tensor(), bb.as_tensor(), 1e-5)?.0),
        &|| {
            // candle-nn's training-mode batch norm.
            let bn = candle_nn::BatchNorm::new(
                4,
                Tensor::zeros(4, DType::F32, &Device::Cpu)?,
                Tensor::ones(4, DType::F32, &Device::Cpu)?,
                bw.as_tensor().clone(),
                bb.as_tensor().clone(),
                1e-5,
            )?;
            bn.forward_train(y4.as_tensor())
        },
        1e-4,
    );
    let (q, k, v) = (
        randn(&[2, 3, 5, 4]),
        randn(&[2, 3, 7, 4]),
        randn(&[2, 3, 7, 4]),
    );
    let mask = Tensor::from_vec(
        (0..14)
            .map(|i| if i % 7 == 6 { -1e9f32 } else { 0.0 })
            .collect(),
        (2, 1, 1, 7),
        &Device::Cpu,
    )
    .unwrap();
    check_grads(
        &[&q, &k, &v],
        &|| {
            attention(
                q.as_tensor(),
                k.as_tensor(),
                v.as_tensor(),
                0.5,
                Some(&mask),
                None,
            )
        },
        &|| {
            let s = (q.as_tensor().matmul(&k.as_tensor().t()?)? * 0.5)?.broadcast_add(&mask)?;
            candle_nn::ops::softmax(&s, D::Minus1)?.matmul(v.as_tensor())
        },
        1e-4,
    );
    // With dropout, the backward pass drops what the forward pass dropped: the gradient
    // matches finite differences of the same seeded forward.
    let drop = Some((0.3f32, 7u64));
    let out = attention(q.as_tensor(), k.as_tensor(), v.as_tensor(), 0.5, None, drop).unwrap();
    let g = out.sum_all().unwrap().backward().unwrap();
    let gv: Vec<f32> = g.get(&v).unwrap().flatten_all().unwrap().to_vec1().unwrap();
    let base = v
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let eps = 1e-2f32;
    let mut bumped = base.clone();
    bumped[5] += eps;
    let vb = Tensor::from_vec(bumped, v.shape(), &Device::Cpu).unwrap();
    let f = |v: &Tensor| -> f32 {
        attention(q.as_tensor(), k.as_tensor(), v, 0.5, None, drop)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar()
            .unwrap()
    };
    let numeric = (f(&vb) - f(v.as_tensor())) / eps;
    assert!((numeric - gv[5]).abs() < 1e-2, "{numeric} vs {}", gv[5]);
}

#[test]
fn a_packed_linear_layer_computes_the_training_layer_with_and_without_gelu() {
    use crate::model::layers::Linear;
    use candle_core::Module;
    let dev = Device::Cpu;
    // Enough work to split 100 outputs (seven panels) between two threads.
    let x = Tensor::randn(0f32, 1.0, (300, 97), &dev).unwrap();
    let w = Tensor::randn(0f32, 1.0, (100, 97), &dev).unwrap();
    let b = Tensor::randn(0f32, 1.0, 100, &dev).unwrap();
    let var = |t: &Tensor| Var::from_tensor(t).unwrap().as_tensor().clone();
    let training = Linear::new(var(&w), Some(var(&b))).unwrap();
    let packed = Linear::new(w.clone(), Some(b.clone())).unwrap();
    assert!(matches!(packed, Linear::Packed(_)) && matches!(training, Linear::Tensors { .. }));
    let x3 = x.reshape((3, 100, 97)).unwrap();
    let want = training.forward(&x3).unwrap();
    assert!(max_diff(&packed.forward(&x3).unwrap(), &want) < 1e-4);
    let fused = packed.forward_gelu(&x3).unwrap();
    assert!(max_diff(&fused, &training.forward_gelu(&x3).unwrap()) < 1e-4);
    let no_bias = Linear::new(w.clone(), None).unwrap().forward(&x).unwrap();
    assert!(max_diff(&no_bias, &x.matmul(&w.t().unwrap()).unwrap()) < 1e-4);
}

#[test]
fn frozen_attention_matches_the_training_path_with_a_key_mask() {
    let dev = Device::Cpu;
    let (b, nq, nk, heads, d) = (2, 9, 7, 3, 12);
    let q = Tensor::randn(0f32, 1.0, (b, nq, d), &dev).unwrap();
    let k = Tensor::randn(0f32, 1.0, (b, nk, d), &dev).unwrap();
    let v = Tensor::randn(0f32, 1.0, (b, nk, d), &dev).unwrap();
    let keep = Tensor::new(
        &[[1f32, 1., 1., 1., 1., 0., 0.], [1., 1., 1., 1., 1., 1., 1.]],
        &dev,
    )
    .unwrap();
    let mask = crate::model::layers::key_mask(&keep).unwrap();
    let split = |t: &Tensor| {
        let (b, n, _) = t.dims3().unwrap();
        t.reshape((b, n, heads, d / heads))
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap()
    };
    let scale = 0.37;
    let want = attention(&split(&q), &split(&k), &split(&v), scale, Some(&mask), None)
        .unwrap()
        .transpose(1, 2)
        .unwrap()
        .reshape((b, nq, d))
        .unwrap();
    let got = frozen_attention(&q, &k, &v, heads, scale, Some(&mask)).unwrap();
    assert!(max_diff(&got, &want) < 1e-5, "{}", max_diff(&got, &want));
    let unmasked = attention(&split(&q), &split(&k), &split(&v), scale, None, None)
        .unwrap()
        .transpose(1, 2)
        .unwrap()
        .reshape((b, nq, d))
        .unwrap();
    let got = frozen_attention(&q, &k, &v, heads, scale, None).unwrap();
    assert!(max_diff(&got, &unmasked) < 1e-5);
}

#[test]
fn frozen_depth_mix_matches_the_training_mix() {
    use crate::model::encoder::Encoder;
    use crate::model::layers::rms_normalise;
    let dev = Device::Cpu;
    // 21 features: lanes of 16 and a tail; 2×5 tokens: parallel blocks of 8 rows and a rest.
    let (b, n, d) = (2, 5, 21);
    let sources: Vec<Tensor> = (0..4)
        .map(|i| (Tensor::randn(0f32, 1.0, (b, n, d), &dev).unwrap() * (1.0 + i as f64)).unwrap())
        .collect();
    let keys: Vec<Tensor> = sources.iter().map(|s| rms_normalise(s).unwrap()).collect();
    for q in [
        Tensor::randn(0f32, 1.0, d, &dev).unwrap(),
        Tensor::randn(0f32, 1.0, (n, d), &dev).unwrap(),
    ] {
        let want = Encoder::mix(&sources, &keys, &q).unwrap();
        let got = frozen_depth_mix(&sources, &q).unwrap();
        assert!(max_diff(&got, &want) < 1e-5, "{}", max_diff(&got, &want));
    }
    let wrong = Tensor::zeros((n + 1, d), DType::F32, &dev).unwrap();
    assert!(frozen_depth_mix(&sources, &wrong).is_err());
}

#[test]
fn the_decoder_scatter_places_every_tap_in_both_layouts() {
    let dev = Device::Cpu;
    let (b, h, w, c) = (2, 3, 5, 4);
    let y = Tensor::randn(0f32, 1.0, (b, h * w, 4 * c), &dev).unwrap();
    let scale: Vec<f32> = (0..c).map(|i| 0.5 + i as f32).collect();
    let shift: Vec<f32> = (0..c).map(|i| 0.3 - 0.2 * i as f32).collect();
    // The reference by reshapes: taps [B, h, w, C, dy, dx] → [B, C, h, dy, w, dx].
    let grid = y
        .reshape((b, h, w, c, 2, 2))
        .unwrap()
        .permute((0, 3, 1, 4, 2, 5))
        .unwrap()
        .reshape((b, c, 2 * h, 2 * w))
        .unwrap();
    let per_channel = |v: &[f32]| Tensor::from_slice(v, (1, c, 1, 1), &dev).unwrap();
    let want = grid
        .broadcast_mul(&per_channel(&scale))
        .unwrap()
        .broadcast_add(&per_channel(&shift))
        .unwrap()
        .relu()
        .unwrap();
    let affine = || (scale.clone(), shift.clone());
    let planes = scatter_affine_relu(&y, (h, w), affine(), GridLayout::ChannelMajor).unwrap();
    assert_eq!(planes.dims(), &[b, c, 2 * h, 2 * w]);
    assert_eq!(max_diff(&planes, &want), 0.0);
    let cells = scatter_affine_relu(&y, (h, w), affine(), GridLayout::PixelMajor).unwrap();
    let want_cells = want
        .permute((0, 2, 3, 1))
        .unwrap()
        .reshape((b, 4 * h * w, c))
        .unwrap();
    assert_eq!(max_diff(&cells, &want_cells), 0.0);
    // Taps that do not match the channels are refused.
    assert!(scatter_affine_relu(&y, (h, w + 1), affine(), GridLayout::PixelMajor).is_err());
}
