//! The library use: build a scene in code, render it into a custom sink, receive
//! strips in order.

use glam::Vec3;
use scanrender::camera::Camera;
use scanrender::film::Strip;
use scanrender::geometry::mesh::TriangleMesh;
use scanrender::scene::{ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::{param, Light, Material};
use scanrender::sink::{ImageInfo, Sink};
use scanrender::{render, RenderOptions, Scene};

/// A sink that only keeps a running sum per strip.
#[derive(Default)]
struct Summer {
    began: Option<ImageInfo>,
    next_row: u32,
    sums: Vec<f64>,
    finished: bool,
}

impl Sink for Summer {
    fn begin(&mut self, info: &ImageInfo) -> scanrender::Result<()> {
        self.began = Some(info.clone());
        Ok(())
    }
    fn write_strip(&mut self, s: Strip) -> scanrender::Result<()> {
        assert_eq!(s.y0, self.next_row, "strips in order");
        self.next_row += s.rows;
        self.sums.push(s.rgba.iter().map(|p| f64::from(p[0])).sum());
        Ok(())
    }
    fn finish(&mut self) -> scanrender::Result<()> {
        self.finished = true;
        Ok(())
    }
}

/// A camera on +z looking at the origin.
fn front_camera() -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, 4.0),
        look_at: Vec3::ZERO,
        up: Vec3::Y,
        fov_y: 45.0,
        near: 0.1,
        far: 10.0,
        view: None,
    }
}

/// A one-triangle mesh with computed normals.
fn triangle(v: [Vec3; 3]) -> TriangleMesh {
    let mut mesh = TriangleMesh {
        positions: v.to_vec(),
        indices: vec![[0, 1, 2]],
        colors: None,
        opacities: None,
        ..Default::default()
    };
    mesh.compute_vertex_normals();
    mesh
}

#[test]
fn scene_built_in_code_renders_into_a_custom_sink() {
    let mesh = triangle([
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ]);
    let scene = Scene {
        image: ImageSettings {
            width: 40,
            height: 30,
            samples: 4,
            ..Default::default()
        },
        render: RenderSettings {
            strip_height: 8,
            ..Default::default()
        },
        origin: glam::DVec3::ZERO,
        camera: front_camera(),
        lights: vec![Light::distant(Vec3::new(0.0, 0.0, -1.0), Vec3::ONE, 1.0)],
        atmosphere: None,
        materials: vec![Material::from_library(
            "m",
            "matte",
            &[param("Ka", 0.0), param("Kd", 1.0)],
        )
        .unwrap()],
        objects: vec![Object {
            name: "tri".into(),
            shape: Shape::Mesh(mesh),
            material: 0,
            two_sided: false,
            shading_rate: None,
            transform: glam::Mat4::IDENTITY,
            parametric: Default::default(),
        }],
        ..Default::default()
    };
    let mut sink = Summer::default();
    let stats = render(&scene, &RenderOptions::default(), &mut sink).unwrap();
    assert!(sink.finished);
    assert_eq!(sink.began.unwrap().width, 40);
    assert_eq!(sink.sums.len(), 4); // 30 rows in strips of 8
    assert!(
        sink.sums.iter().sum::<f64>() > 50.0,
        "the lit triangle shows"
    );
    assert_eq!(stats.triangles_in, 1);
}

#[test]
fn one_sided_objects_cull_back_faces() {
    // Clockwise seen from the camera at +z: a back face.
    let mesh = triangle([
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
    ]);
    let mut scene = Scene {
        image: ImageSettings {
            width: 16,
            height: 16,
            samples: 1,
            ..Default::default()
        },
        render: RenderSettings::default(),
        origin: glam::DVec3::ZERO,
        camera: front_camera(),
        lights: vec![],
        atmosphere: None,
        materials: vec![Material::from_library("c", "constant", &[]).unwrap()],
        objects: vec![Object {
            name: "t".into(),
            shape: Shape::Mesh(mesh),
            material: 0,
            two_sided: false,
            shading_rate: None,
            transform: glam::Mat4::IDENTITY,
            parametric: Default::default(),
        }],
        ..Default::default()
    };
    let mut sink = scanrender::sink::MemorySink::default();
    render(&scene, &RenderOptions::default(), &mut sink).unwrap();
    assert!(sink.rgba.iter().all(|p| p[3] == 0.0), "culled");
    scene.objects[0].two_sided = true;
    render(&scene, &RenderOptions::default(), &mut sink).unwrap();
    assert!(sink.rgba.iter().any(|p| p[3] == 1.0), "two-sided shows");
}
