//! Time streaming a topic's messages with and without decoding them (a profiling aid).
use lidarcal_bag::decode::{pointcloud2, MsgReader};
use lidarcal_bag::Bag;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let bag = Bag::open(std::path::Path::new(&a[1])).unwrap();
    let topic = vec![a[2].clone()];
    let t = std::time::Instant::now();
    let mut bytes = 0;
    for m in bag.messages(Some(&topic)).unwrap() {
        bytes += m.unwrap().data.len();
    }
    let s1 = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let mut pts = 0;
    for m in bag.messages(Some(&topic)).unwrap() {
        let m = m.unwrap();
        let mut r = MsgReader::new(&m.data, m.topic.encoding).unwrap();
        pts += pointcloud2::parse(&mut r)
            .unwrap()
            .to_cloud()
            .unwrap()
            .0
            .len();
    }
    let s2 = t.elapsed().as_secs_f64();
    println!("{bytes} bytes: stream {s1:.3} s, stream+decode {s2:.3} s ({pts} points)");
}
