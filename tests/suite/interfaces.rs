//! The Rust message types match msg/ field for field: each .msg/.srv is parsed (standard types
//! expanded from their definitions) and compared with the shape serde sees in the Rust type.

use serde::ser::{self, Serialize};

use reassembly::ros::msg::*;

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Prim(&'static str),
    Seq(Box<Shape>),
    Struct(Vec<(String, Shape)>),
}

// ---- The shape of a Rust value, by a recording serde serializer. ----

#[derive(Debug)]
struct Unsupported(String);
impl std::fmt::Display for Unsupported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Unsupported {}
impl ser::Error for Unsupported {
    fn custom<T: std::fmt::Display>(m: T) -> Self {
        Unsupported(m.to_string())
    }
}

struct Rec;
struct SeqRec(Vec<Shape>);
struct StructRec(Vec<(String, Shape)>);

fn shape<T: Serialize + ?Sized>(v: &T) -> Shape {
    v.serialize(Rec).expect("serialisable message")
}

macro_rules! prim {
    ($($f:ident: $t:ty => $n:expr),*) => { $(fn $f(self, _: $t) -> Result<Shape, Unsupported> { Ok(Shape::Prim($n)) })* };
}
macro_rules! unsupported {
    ($($f:ident: $t:ty),*) => { $(fn $f(self, _: $t) -> Result<Shape, Unsupported> { Err(Unsupported(stringify!($f).into())) })* };
}

impl ser::Serializer for Rec {
    type Ok = Shape;
    type Error = Unsupported;
    type SerializeSeq = SeqRec;
    type SerializeTuple = ser::Impossible<Shape, Unsupported>;
    type SerializeTupleStruct = ser::Impossible<Shape, Unsupported>;
    type SerializeTupleVariant = ser::Impossible<Shape, Unsupported>;
    type SerializeMap = ser::Impossible<Shape, Unsupported>;
    type SerializeStruct = StructRec;
    type SerializeStructVariant = ser::Impossible<Shape, Unsupported>;
    prim!(serialize_bool: bool => "bool", serialize_i8: i8 => "int8", serialize_i16: i16 => "int16",
          serialize_i32: i32 => "int32", serialize_i64: i64 => "int64", serialize_u8: u8 => "uint8",
          serialize_u16: u16 => "uint16", serialize_u32: u32 => "uint32", serialize_u64: u64 => "uint64",
          serialize_f32: f32 => "float32", serialize_f64: f64 => "float64", serialize_str: &str => "string");
    unsupported!(serialize_char: char, serialize_bytes: &[u8], serialize_unit_struct: &'static str);
    fn serialize_none(self) -> Result<Shape, Unsupported> {
        Err(Unsupported("option".into()))
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _: &T) -> Result<Shape, Unsupported> {
        Err(Unsupported("option".into()))
    }
    fn serialize_unit(self) -> Result<Shape, Unsupported> {
        Err(Unsupported("unit".into()))
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<Shape, Unsupported> {
        Err(Unsupported("enum".into()))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _: &'static str, v: &T) -> Result<Shape, Unsupported> {
        v.serialize(Rec)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Shape, Unsupported> {
        Err(Unsupported("enum".into()))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqRec, Unsupported> {
        Ok(SeqRec(Vec::new()))
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unsupported> {
        Err(Unsupported("map".into()))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<StructRec, Unsupported> {
        Ok(StructRec(Vec::new()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Unsupported> {
        Err(Unsupported("enum".into()))
    }
}

impl ser::SerializeSeq for SeqRec {
    type Ok = Shape;
    type Error = Unsupported;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Unsupported> {
        self.0.push(v.serialize(Rec)?);
        Ok(())
    }
    fn end(self) -> Result<Shape, Unsupported> {
        let first =
            self.0.first().cloned().ok_or_else(|| Unsupported("samples need one element in every array".into()))?;
        Ok(Shape::Seq(Box::new(first)))
    }
}

impl ser::SerializeStruct for StructRec {
    type Ok = Shape;
    type Error = Unsupported;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, k: &'static str, v: &T) -> Result<(), Unsupported> {
        self.0.push((k.to_string(), v.serialize(Rec)?));
        Ok(())
    }
    fn end(self) -> Result<Shape, Unsupported> {
        Ok(Shape::Struct(self.0))
    }
}

// ---- The shape a .msg file defines. ----

const STANDARD: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec"),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"),
    (
        "sensor_msgs/JointState",
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
    ),
    // visualization_msgs/MarkerArray as Jazzy defines it, with what it contains (types within a
    // package written with their package; the DDS suite checks the real thing with rclpy).
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"),
    ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a"),
    ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data"),
    ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v"),
    ("visualization_msgs/MeshFile", "string filename\nuint8[] data"),
    (
        "visualization_msgs/Marker",
        "int32 ARROW=0\nint32 SPHERE_LIST=7\nint32 LINE_LIST=5\nint32 TEXT_VIEW_FACING=9\nint32 ADD=0\n\
         std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
         geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
         geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
         sensor_msgs/CompressedImage texture\nvisualization_msgs/UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
         visualization_msgs/MeshFile mesh_file\nbool mesh_use_embedded_materials",
    ),
    ("visualization_msgs/MarkerArray", "visualization_msgs/Marker[] markers"),
];

fn definition(ty: &str) -> String {
    if let Some((_, d)) = STANDARD.iter().find(|(n, _)| *n == ty) {
        return d.to_string();
    }
    let local = ty.strip_prefix("reassembly_interfaces/").unwrap_or(ty);
    let path = format!("{}/msg/msg/{local}.msg", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|_| panic!("no definition of {ty} ({path})"))
}

fn parse(text: &str) -> Shape {
    let mut fields = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        if line.contains('=') {
            continue; // a constant: TYPE NAME=VALUE
        }
        let mut parts = line.split_whitespace();
        let (ty, name) = (parts.next().unwrap(), parts.next().expect("type and name"));
        fields.push((name.to_string(), field_shape(ty)));
    }
    if fields.is_empty() {
        fields.push(("structure_needs_at_least_one_member".into(), Shape::Prim("uint8")));
    }
    Shape::Struct(fields)
}

fn field_shape(ty: &str) -> Shape {
    if let Some(inner) = ty.strip_suffix("[]") {
        return Shape::Seq(Box::new(field_shape(inner)));
    }
    match ty {
        "bool" | "int8" | "int16" | "int32" | "int64" | "uint8" | "uint16" | "uint32" | "uint64" | "float32"
        | "float64" | "string" => Shape::Prim(Box::leak(ty.to_string().into_boxed_str())),
        _ => parse(&definition(
            if ty.contains('/') { ty.to_string() } else { format!("reassembly_interfaces/{ty}") }.as_str(),
        )),
    }
}

fn srv(name: &str) -> (Shape, Shape) {
    let text = std::fs::read_to_string(format!("{}/msg/srv/{name}.srv", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let (req, resp) = text.split_once("\n---").expect("request --- response");
    (parse(req), parse(resp))
}

// ---- Samples: one element in every array, so element types show. ----

fn sample_joint_state() -> JointState {
    JointState {
        header: Header::default(),
        name: vec!["a".into()],
        position: vec![0.0],
        velocity: vec![0.0],
        effort: vec![0.0],
    }
}
fn sample_joint_design() -> JointDesign {
    JointDesign { q: vec![0.0], ..Default::default() }
}
fn sample_design() -> MechanismDesign {
    MechanismDesign { joints: vec![sample_joint_design()], ..Default::default() }
}
fn sample_request() -> ReassembleRequest {
    ReassembleRequest {
        changes: vec![DesignChange { parameter: "x".into(), value: vec![0.0] }],
        free: vec!["q".into()],
        ..Default::default()
    }
}
fn sample_response() -> ReassembleResponse {
    ReassembleResponse {
        joint_state: sample_joint_state(),
        design: vec![sample_joint_design()],
        cut_joints: vec!["S23".into()],
        cut_residuals: vec![0.0],
        nearest_feasible: vec![DesignChange { parameter: "x".into(), value: vec![0.0] }],
        ..Default::default()
    }
}

fn sample_sensitivity() -> Sensitivity {
    Sensitivity { unknowns: vec!["R41.q[0]".into()], values: vec![0.0], ..Default::default() }
}

fn sample_markers() -> MarkerArray {
    let m = Marker {
        points: vec![Point::default()],
        colors: vec![ColorRgba::default()],
        texture: CompressedImage { data: vec![0], ..Default::default() },
        uv_coordinates: vec![UvCoordinate::default()],
        mesh_file: MeshFile { data: vec![0], ..Default::default() },
        ..Default::default()
    };
    MarkerArray { markers: vec![m] }
}

#[test]
fn messages_match_their_msg_files() {
    assert_eq!(shape(&sample_markers()), parse(&definition("visualization_msgs/MarkerArray")));
    assert_eq!(shape(&sample_sensitivity()), parse(&definition("Sensitivity")));
    assert_eq!(shape(&sample_joint_design()), parse(&definition("JointDesign")));
    assert_eq!(shape(&sample_design()), parse(&definition("MechanismDesign")));
    assert_eq!(shape(&DesignChange { parameter: "x".into(), value: vec![1.0] }), parse(&definition("DesignChange")));
    assert_eq!(shape(&sample_request()), parse(&definition("DesignRequest")));
    assert_eq!(shape(&sample_response()), parse(&definition("ReassembleResult")));
    assert_eq!(shape(&sample_joint_state()), parse(&definition("sensor_msgs/JointState")));
}

#[test]
fn services_match_their_srv_files() {
    let (req, resp) = srv("Reassemble");
    assert_eq!(shape(&sample_request()), req);
    assert_eq!(shape(&sample_response()), resp);
    let (req, resp) = srv("GetDesign");
    assert_eq!(shape(&Empty::default()), req);
    assert_eq!(shape(&GetDesignResponse { design: sample_design(), joint_state: sample_joint_state() }), resp);
    let (req, resp) = srv("Analyze");
    assert_eq!(shape(&AnalyzeRequest { free: vec!["q".into()], sensitivity: vec!["S23.s_parent".into()] }), req);
    let sample = AnalyzeResponse {
        idle: vec!["U12.q[1]".into()],
        sensitivities: vec![sample_sensitivity()],
        ..Default::default()
    };
    assert_eq!(shape(&sample), resp);
}

#[test]
fn status_constants_match_the_srv_file() {
    let text = std::fs::read_to_string(format!("{}/msg/srv/Reassemble.srv", env!("CARGO_MANIFEST_DIR"))).unwrap();
    for (name, value) in [
        ("STATUS_CONVERGED", status::CONVERGED),
        ("STATUS_NOT_CONVERGED", status::NOT_CONVERGED),
        ("STATUS_INVALID_REQUEST", status::INVALID_REQUEST),
        ("STATUS_TIMED_OUT", status::TIMED_OUT),
        ("STATUS_STORAGE_ERROR", status::STORAGE_ERROR),
    ] {
        assert!(text.contains(&format!("uint8 {name}={value}")), "{name}");
    }
}

#[test]
fn every_msg_and_srv_file_is_listed_in_cmakelists() {
    let dir = env!("CARGO_MANIFEST_DIR");
    let cmake = std::fs::read_to_string(format!("{dir}/msg/CMakeLists.txt")).unwrap();
    for sub in ["msg", "srv"] {
        for e in std::fs::read_dir(format!("{dir}/msg/{sub}")).unwrap() {
            let f = e.unwrap().file_name().into_string().unwrap();
            assert!(cmake.contains(&format!("\"{sub}/{f}\"")), "{sub}/{f} is not in rosidl_generate_interfaces");
        }
    }
}
