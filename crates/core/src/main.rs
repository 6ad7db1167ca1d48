fn main() { soltex_core::main() }
