//! Rectification: a cropped rectifier is exactly a window of the full one.

use icesight::calib::StereoCalib;
use icesight::stereo::Rectifier;
use opencv::core::{Mat, Rect};
use opencv::prelude::*;

fn read(p: &std::path::Path) -> Mat {
    icesight::image::read(p, icesight::image::Mode::Colour).expect("image")
}

#[test]
fn a_cropped_rectifier_is_a_window_of_the_full_frame() {
    // The raw fixture: distortion and a relative rotation, so the maps are not a plain shift.
    let dir = crate::common::fixtures().join("lab-2-raw-dim");
    let calib = StereoCalib::load(&dir.join("calib.yml")).expect("calib");
    let (l, r) = (read(&dir.join("left.png")), read(&dir.join("right.png")));
    let full = Rectifier::new(&calib, 1280, 960).expect("full");
    let (x, y, w, h) = (128, 224, 1024, 512);
    let crop = Rectifier::new(&calib, 1280, 960).and_then(|c| c.cropped(x, y, w, h)).expect("cropped");
    assert_eq!((crop.size(), crop.input_size(), crop.origin()), ((w, h), (1280, 960), (x, y)));
    let (mut fl, mut fr, mut cl, mut cr) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
    full.remap_pair(&l, &r, &mut fl, &mut fr).expect("full remap");
    crop.remap_pair(&l, &r, &mut cl, &mut cr).expect("cropped remap");
    assert_eq!((cl.cols(), cl.rows()), (w as i32, h as i32));
    let window = Rect::new(x as i32, y as i32, w as i32, h as i32);
    for (c, f) in [(&cl, &fl), (&cr, &fr)] {
        let mut diff = Mat::default();
        opencv::core::absdiff(c, &Mat::roi(f, window).expect("roi"), &mut diff).expect("absdiff");
        let mut max = 0.0;
        opencv::core::min_max_loc(&diff.reshape(1, 0).expect("reshape"), None, Some(&mut max), None, None, &opencv::core::no_array()).expect("max");
        assert_eq!(max, 0.0, "the cropped remap is the full remap's window, pixel for pixel");
    }
    // Coordinates: window pixel (u, v) is full-frame pixel (u + x, v + y), in and out.
    let (dx, dy) = (f64::from(x), f64::from(y));
    for (u, v, d) in [(10.0, 20.0, 130.0), (500.5, 255.25, 128.0), (1000.0, 500.0, 131.5)] {
        let a = crop.left_to_input(u, v);
        let b = full.left_to_input(u + dx, v + dy);
        assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
        let a = crop.right_to_input(u - d, v);
        let b = full.right_to_input(u - d + dx, v + dy);
        assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
        let a = crop.left_to_input(u, v);
        let back = crop.left_to_rectified(a.0, a.1);
        assert!((back.0 - u).abs() < 1e-6 && (back.1 - v).abs() < 1e-6, "round trip {back:?}");
        let p = crop.triangulate((u, v), (u - d, v)).expect("in front");
        let q = full.triangulate((u + dx, v + dy), (u - d + dx, v + dy)).expect("in front");
        assert!((p - q).norm() < 1e-12, "same point from either frame: {p} vs {q}");
    }
    assert!(Rectifier::new(&calib, 1280, 960).and_then(|c| c.cropped(300, 0, 1024, 512)).is_err(), "a window outside the frame is refused");
}


#[test]
fn the_loop_rectifies_only_the_boards_crop() {
    let board = icesight::board::Board::embedded_default().expect("sim board");
    let calib = crate::common::fixtures().join("lab-1").join("calib.yml");
    let c = icesight::device::Calibrations::load_cropped(&calib, &[], true, (1280, 960), 1, Some(&board.frame));
    let r = c.for_pair(None).expect("built");
    assert_eq!((r.input_size(), r.size(), r.origin()), ((1280, 960), (1280, 512), (0, 224)));
    // A stored pair of another size gets the crop centred in its own frame.
    let mut small = board.frame.clone();
    (small.crop_x, small.crop_y) = (Some(600), None);
    let c = icesight::device::Calibrations::load_cropped(&calib, &[], true, (1280, 960), 2, Some(&small));
    let r = c.for_pair(None).expect("built at 640x480");
    assert_eq!((r.input_size(), r.size(), r.origin()), ((640, 480), (640, 480), (0, 0)), "the crop is clamped to the smaller eye");
}
