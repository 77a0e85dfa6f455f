//! The ROS 2 message definitions seafuse writes, as `ros2msg` schema text
//! (the type's definition, then each type it uses after a line of `=` and
//! `MSG: <package>/<Type>`, as rosbag2 stores them).

/// A ROS 2 message type: its name and its `ros2msg` schema text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ros2Type {
    pub name: &'static str,
    pub definition: &'static str,
}

macro_rules! dep {
    ($name:literal, $text:expr) => {
        concat!(
            "\n================================================================================\nMSG: ",
            $name,
            "\n",
            $text
        )
    };
}

pub const POINT_CLOUD2: Ros2Type = Ros2Type {
    name: "sensor_msgs/msg/PointCloud2",
    definition: concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool    is_bigendian\nuint32  point_step\nuint32  row_step\nuint8[] data\nbool is_dense\n",
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!(
            "sensor_msgs/PointField",
            "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\nstring name\nuint32 offset\nuint8  datatype\nuint32 count\n"
        ),
    ),
};

pub const NAV_SAT_FIX: Ros2Type = Ros2Type {
    name: "sensor_msgs/msg/NavSatFix",
    definition: concat!(
        "std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\nuint8 COVARIANCE_TYPE_UNKNOWN = 0\nuint8 COVARIANCE_TYPE_APPROXIMATED = 1\nuint8 COVARIANCE_TYPE_DIAGONAL_KNOWN = 2\nuint8 COVARIANCE_TYPE_KNOWN = 3\nuint8 position_covariance_type\n",
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!(
            "sensor_msgs/NavSatStatus",
            "int8 STATUS_NO_FIX =  -1\nint8 STATUS_FIX =      0\nint8 STATUS_SBAS_FIX = 1\nint8 STATUS_GBAS_FIX = 2\nint8 status\nuint16 SERVICE_GPS =     1\nuint16 SERVICE_GLONASS = 2\nuint16 SERVICE_COMPASS = 4\nuint16 SERVICE_GALILEO = 8\nuint16 service\n"
        ),
    ),
};

pub const POSE_STAMPED_TYPE: Ros2Type = Ros2Type {
    name: "geometry_msgs/msg/PoseStamped",
    definition: concat!(
        "std_msgs/Header header\nPose pose\n",
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
        dep!("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
        dep!("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ),
};

pub const PATH: Ros2Type = Ros2Type {
    name: "nav_msgs/msg/Path",
    definition: concat!(
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!("geometry_msgs/PoseStamped", "std_msgs/Header header\nPose pose\n"),
        dep!("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
        dep!("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
        dep!("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ),
};

pub const TF_MESSAGE: Ros2Type = Ros2Type {
    name: "tf2_msgs/msg/TFMessage",
    definition: concat!(
        "geometry_msgs/TransformStamped[] transforms\n",
        dep!(
            "geometry_msgs/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        ),
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n"),
        dep!("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        dep!("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ),
};

pub const DIAGNOSTIC_ARRAY: Ros2Type = Ros2Type {
    name: "diagnostic_msgs/msg/DiagnosticArray",
    definition: concat!(
        "std_msgs/Header header\nDiagnosticStatus[] status\n",
        dep!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        dep!(
            "diagnostic_msgs/DiagnosticStatus",
            "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n"
        ),
        dep!("diagnostic_msgs/KeyValue", "string key\nstring value\n"),
    ),
};

pub const LOG: Ros2Type = Ros2Type {
    name: "rcl_interfaces/msg/Log",
    definition: concat!(
        "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\nbuiltin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n",
        dep!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ),
};

/// Raw sensor bytes: `data` is the bytes exactly as received, one
/// dimension labelled `bytes`; the receive time is the message's log time.
pub const BYTES: Ros2Type = Ros2Type {
    name: "std_msgs/msg/UInt8MultiArray",
    definition: concat!(
        "MultiArrayLayout layout\nuint8[] data\n",
        dep!("std_msgs/MultiArrayLayout", "MultiArrayDimension[] dim\nuint32 data_offset\n"),
        dep!("std_msgs/MultiArrayDimension", "string label\nuint32 size\nuint32 stride\n"),
    ),
};

/// Any other JSON topic: the message's JSON text as it was logged.
pub const STRING: Ros2Type = Ros2Type { name: "std_msgs/msg/String", definition: "string data\n" };
