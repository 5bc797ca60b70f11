//! Message definitions written into bags, so that other tools (rosbag, rosbags, Foxglove)
//! can decode what lidarcal writes: the ROS1 text with its MD5 sum, and ROS2's `ros2msg`.

/// One message type as a file declares it.
#[derive(Clone, Copy, Debug)]
pub struct Schema {
    /// ROS1 name (`sensor_msgs/PointCloud2`).
    pub ros1_name: &'static str,
    /// ROS2 name (`sensor_msgs/msg/PointCloud2`).
    pub ros2_name: &'static str,
    /// ROS1's MD5 of the definition (as genmsg computes it).
    pub md5: &'static str,
    /// The full definition, dependencies after `MSG:` separators (ROS1 flavour: the Header
    /// has `seq`).
    pub ros1_definition: &'static str,
    /// The ROS2 definition.
    pub ros2_definition: &'static str,
}

const SEP: &str =
    "================================================================================\n";

macro_rules! sep {
    () => {
        "================================================================================\n"
    };
}

const _: () = assert!(SEP.len() == 81);

/// `sensor_msgs/PointCloud2`.
pub const POINTCLOUD2: Schema = Schema {
    ros1_name: "sensor_msgs/PointCloud2",
    ros2_name: "sensor_msgs/msg/PointCloud2",
    md5: "1158d486dd51d683ce2f1be655c3c181",
    ros1_definition: concat!(
        "Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        sep!(),
        "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n",
        sep!(),
        "MSG: sensor_msgs/PointField\nuint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\nstring name\nuint32 offset\nuint8  datatype\nuint32 count\n"
    ),
    ros2_definition: concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        sep!(),
        "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
        sep!(),
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
        sep!(),
        "MSG: sensor_msgs/PointField\nuint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n"
    ),
};

/// `tf2_msgs/TFMessage`.
pub const TF_MESSAGE: Schema = Schema {
    ros1_name: "tf2_msgs/TFMessage",
    ros2_name: "tf2_msgs/msg/TFMessage",
    md5: "94810edda583a504dfda3829e70d7eec",
    ros1_definition: concat!(
        "geometry_msgs/TransformStamped[] transforms\n",
        sep!(),
        "MSG: geometry_msgs/TransformStamped\nHeader header\nstring child_frame_id\nTransform transform\n",
        sep!(),
        "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n",
        sep!(),
        "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n",
        sep!(),
        "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
        sep!(),
        "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    ),
    ros2_definition: concat!(
        "geometry_msgs/TransformStamped[] transforms\n",
        sep!(),
        "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        sep!(),
        "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
        sep!(),
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
        sep!(),
        "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n",
        sep!(),
        "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
        sep!(),
        "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    ),
};
