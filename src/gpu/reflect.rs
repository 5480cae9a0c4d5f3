//! Reflection of a composed kernel ([`KernelSource`]) by naga, before wgpu sees it.

use super::{Access, KernelSource};

/// Check a composed kernel's bindings by naga reflection: the module validates; its bindings
/// are exactly the declared ones (group 0, in order, by name, in the declared address space);
/// the entry point `main` uses every one of them; read-write storage is written and read-only
/// storage and uniforms are read. A composition that left a hook uncalled or bound a buffer
/// under the wrong name fails here with the kernel's label.
pub fn check_bindings(src: &KernelSource) -> Result<(), String> {
    let wgsl = src.wgsl();
    let module = naga::front::wgsl::parse_str(&wgsl).map_err(|e| {
        format!(
            "{}: WGSL parse error:\n{}",
            src.label,
            e.emit_to_string(&wgsl)
        )
    })?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    let info = validator.validate(&module).map_err(|e| {
        format!(
            "{}: validation error:\n{}",
            src.label,
            e.emit_to_string(&wgsl)
        )
    })?;
    let ep = module
        .entry_points
        .iter()
        .position(|e| e.name == "main")
        .ok_or_else(|| format!("{}: no entry point main", src.label))?;
    let uses = info.get_entry_point(ep);
    let mut seen = vec![false; src.bindings.len()];
    for (h, g) in module.global_variables.iter() {
        let Some(rb) = &g.binding else { continue };
        let name = g.name.clone().unwrap_or_default();
        let i = rb.binding as usize;
        let decl = src
            .bindings
            .get(i)
            .filter(|d| rb.group == 0 && d.name == name)
            .ok_or_else(|| {
                format!(
                    "{}: binding ({}, {}) {name} is not the declared one",
                    src.label, rb.group, rb.binding
                )
            })?;
        seen[i] = true;
        let space_ok = match (decl.access, g.space) {
            (Access::Uniform, naga::AddressSpace::Uniform) => true,
            (Access::Read, naga::AddressSpace::Storage { access }) => {
                !access.contains(naga::StorageAccess::STORE)
            }
            (Access::ReadWrite, naga::AddressSpace::Storage { access }) => {
                access.contains(naga::StorageAccess::STORE)
            }
            _ => false,
        };
        if !space_ok {
            return Err(format!(
                "{}: binding {name} is not declared {:?}",
                src.label, decl.access
            ));
        }
        let u = uses[h];
        let used = match decl.access {
            Access::ReadWrite => u.contains(naga::valid::GlobalUse::WRITE),
            _ => u.contains(naga::valid::GlobalUse::READ),
        };
        if !used {
            return Err(format!(
                "{}: main does not {} binding {name}",
                src.label,
                if decl.access == Access::ReadWrite {
                    "write"
                } else {
                    "read"
                }
            ));
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(format!(
            "{}: binding {} is declared but not in the module",
            src.label, src.bindings[i].name
        ));
    }
    Ok(())
}
