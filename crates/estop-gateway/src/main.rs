//! estop-gateway: the inline CAN gateway (see the crate documentation).

fn main() {
    println!("estop-gateway {}", env!("CARGO_PKG_VERSION"));
}
