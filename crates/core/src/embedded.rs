//! The `shaders-cpu/` modules built into the binary, so that `uses 'chapter5.stx'` works from
//! any folder after `cargo install` (files on disk — the scene's folder, `--lib`, the
//! `shaders-cpu/` found by [`crate::shaders_dir`] — still take precedence). A test checks the
//! list against the folder.

/// `(name a `uses` gives, text)` of every module of `shaders-cpu/`.
pub const MODULES: &[(&str, &str)] = &[
    (
        "chapter5.stx",
        include_str!("../../../shaders-cpu/chapter5.stx"),
    ),
    (
        "debut_tex.stx",
        include_str!("../../../shaders-cpu/debut_tex.stx"),
    ),
    ("die.stx", include_str!("../../../shaders-cpu/die.stx")),
    ("fog.stx", include_str!("../../../shaders-cpu/fog.stx")),
    (
        "groundfog.stx",
        include_str!("../../../shaders-cpu/groundfog.stx"),
    ),
    ("holes.stx", include_str!("../../../shaders-cpu/holes.stx")),
    ("mcube.stx", include_str!("../../../shaders-cpu/mcube.stx")),
    ("mzact.stx", include_str!("../../../shaders-cpu/mzact.stx")),
    ("wood.stx", include_str!("../../../shaders-cpu/wood.stx")),
];

#[cfg(test)]
mod tests {
    #[test]
    fn every_module_of_the_folder_is_built_in_with_its_text() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders-cpu");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("shaders-cpu")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".stx"))
            .collect();
        on_disk.sort();
        let built: Vec<&str> = super::MODULES.iter().map(|(n, _)| *n).collect();
        assert_eq!(on_disk, built, "add the module to embedded.rs");
        for (name, text) in super::MODULES {
            assert_eq!(std::fs::read_to_string(dir.join(name)).unwrap(), *text);
        }
    }
}
