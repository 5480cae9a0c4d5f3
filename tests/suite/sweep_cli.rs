//! A reduced sweep end to end through the CLI (small frames, few α): every output exists and
//! parses, and ψ, R² recomputed here from sweep.csv match fits.csv.

use assert_cmd::Command;

#[test]
fn reduced_sweep_writes_a_consistent_report() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("report");
    let o = Command::cargo_bin("phasemag")
        .unwrap()
        .args([
            "sweep",
            "-o",
            out.to_str().unwrap(),
            "--scale",
            "0.2",
            "--frames",
            "25",
            "--alphas",
            "0,3,6",
            "--pyramid",
            "octave",
            "--denoise",
            "none,wiener,tvd",
            "--max-iter",
            "20",
            "--trackers",
            "centroid,klt,phase",
            // 200×100 is below the size where the plan converts levels on its own.
            "--crops",
            "one-sided",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "sweep.csv",
        "fits.csv",
        "summary.json",
        "report.md",
        "p2p_vs_alpha.png",
        "error_vs_alpha.png",
        "scaled_vs_alpha.png",
        "scaled_abs_error.png",
        "trac_vs_alpha.png",
        "history_alpha_half_max.png",
        "frames.png",
        "slices.png",
        "slice_spectra.png",
    ] {
        let p = out.join(f);
        assert!(p.exists(), "missing {f}");
        if f.ends_with(".png") {
            image::open(&p).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let delta_total = summary["delta_p2p_px"].as_f64().unwrap();
    assert!((delta_total - 5.8 * 0.2).abs() < 0.05, "δ' {delta_total}");
    // A pure 5 Hz sinusoid over whole periods lies entirely in the 4-6 Hz band.
    let delta = summary["delta_inband_px"].as_f64().unwrap();
    assert!(
        (delta / delta_total - 1.0).abs() < 1e-6,
        "in-band δ' {delta}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("1.221") && md.contains("Findings"),
        "report lacks the paper's Table 2"
    );
    let converted = summary["fidelity"][0]["one_sided_levels"].as_u64().unwrap();
    assert!(converted >= 1, "{converted} one-sided levels");
    assert!(
        md.contains("Band crops: one-sided on the"),
        "report lacks the crops"
    );
    // report.html beside it: the same report, self-contained (every figure embedded).
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let figures = md.matches("![").count();
    assert!(figures >= 5 && html.matches("src=\"data:image/png;base64,").count() == figures);
    assert!(html.contains("Findings") && html.contains("<table>"));
    assert_tables_render(&md, &html);
    // Figures and the Table 2 layout first; the long per-α table after them, folded.
    let at = |s: &str| {
        md.find(s)
            .unwrap_or_else(|| panic!("report.md lacks {s:?}"))
    };
    assert!(at("Table 2 layout") < at("## Figures") && at("## Figures") < at("## Per-α results"));
    assert!(at("## Figures") < at("## Fidelity by pyramid"));
    assert!(html.contains("<details><summary>"));
    crate::modes::browser_check(&out.join("report.html"), &tmp.path().join("sweep.png"));

    // Recompute ψ and R² from sweep.csv.
    let text = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "magnification,alpha,denoise,tracker,p2p_px,expected_px,error_pct,trac"
    );
    // Without --magnifications every row is the default method's; drop the column.
    let rows: Vec<Vec<String>> = lines
        .map(|l| {
            let c: Vec<String> = l.split(',').map(String::from).collect();
            assert_eq!(c[0], "eulerian");
            c[1..].to_vec()
        })
        .collect();
    let fits = std::fs::read_to_string(out.join("fits.csv")).unwrap();
    let mut checked = 0;
    for l in fits.lines().skip(1) {
        let c: Vec<&str> = l.split(',').skip(1).collect();
        let (d, t) = (c[0], c[1]);
        let psi: f64 = c[2].parse().unwrap();
        let r2: f64 = c[3].parse().unwrap();
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r[1] == d && r[2] == t)
            .map(|r| (r[0].parse().unwrap(), r[3].parse().unwrap()))
            .collect();
        let n = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let slope = sxy / sxx;
        let icpt = my - slope * mx;
        let ss_res: f64 = pts.iter().map(|p| (p.1 - icpt - slope * p.0).powi(2)).sum();
        let ss_tot: f64 = pts.iter().map(|p| (p.1 - my).powi(2)).sum();
        let my_r2 = 1.0 - ss_res / ss_tot;
        assert!(
            (delta / slope - psi).abs() < 1e-9 * psi.abs().max(1.0),
            "{d} {t}: ψ {psi} vs {}",
            delta / slope
        );
        assert!((my_r2 - r2).abs() < 1e-9, "{d} {t}: R² {r2} vs {my_r2}");
        checked += 1;
    }
    assert!(checked >= 6, "only {checked} fits");
}

/// Issue 38.4: every Markdown table of `md` is a table in `html`: as many `<table>`s as the
/// Markdown has delimiter rows, and no paragraph that starts with `|` (a table left as text).
pub fn assert_tables_render(md: &str, html: &str) {
    let tables = md.lines().filter(|l| l.starts_with("|---")).count();
    assert_eq!(
        html.matches("<table>").count(),
        tables,
        "tables in the page"
    );
    let mut rest = html;
    while let Some(i) = rest.find("<p>") {
        rest = &rest[i + 3..];
        assert!(
            !rest.trim_start().starts_with('|'),
            "a paragraph of table text: {}",
            &rest[..rest.len().min(120)]
        );
    }
}

/// The fidelity study: every (bank, depth) variant reported, deeper pyramids measure closer to
/// (1+α)·δ' than the reference depth (issue 9's finding, on a small synthetic), and the
/// self-calibrated ψ is within 0.02 of the truth-based ψ.
#[test]
fn fidelity_study_over_banks_and_depths() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fid");
    let o = Command::cargo_bin("phasemag")
        .unwrap()
        .args([
            "sweep",
            "-o",
            out.to_str().unwrap(),
            "--scale",
            "0.2",
            "--frames",
            "25",
            "--alphas",
            "0,4,8",
            "--denoise",
            "none",
            "--trackers",
            "phase,klt",
            "--pyramids",
            "half-octave,octave",
            "--depths",
            "ref,+2",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "fidelity.csv",
        "fidelity_alpha.csv",
        "gabor_levels.csv",
        "fidelity.png",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let text = std::fs::read_to_string(out.join("fidelity.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 2 * 2 * 2, "2 banks × 2 depths × 2 trackers");
    let psi = |bank: &str, depth: &str, tracker: &str| -> (f64, f64, f64) {
        let r = rows
            .iter()
            .find(|r| {
                r[col("bank")] == bank && r[col("depth")] == depth && r[col("tracker")] == tracker
            })
            .unwrap_or_else(|| panic!("no row {bank} {depth} {tracker}"));
        let v = |n: &str| r[col(n)].parse::<f64>().unwrap();
        (v("psi"), v("r2"), v("psi_self"))
    };
    for bank in ["half-octave", "octave"] {
        for tracker in ["phase", "klt"] {
            let (p0, _, _) = psi(bank, "ref", tracker);
            let (p2, r2, s2) = psi(bank, "ref+2", tracker);
            eprintln!(
                "{bank} {tracker}: ψ ref {p0:.3}, ref+2 {p2:.3} (R² {r2:.4}, ψ_self {s2:.3})"
            );
            assert!(
                (p2 - 1.0).abs() < (p0 - 1.0).abs(),
                "{bank} {tracker}: deeper is not closer"
            );
            assert!(
                (s2 - p2).abs() <= 0.02,
                "{bank} {tracker}: ψ_self {s2} vs ψ {p2}"
            );
        }
    }
    let (p, r2, _) = psi("half-octave", "ref+2", "phase");
    assert!(
        (p - 1.0).abs() <= 0.05 && r2 >= 0.999,
        "half-octave ref+2 phase: ψ {p}, R² {r2}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("Fidelity by pyramid") && md.contains("Self-calibration"));
    // Issue 17.5: the phase tracker is a consistency check; "closest to faithful" and the
    // findings are decided by independent trackers only, and the CSVs say which is which.
    for r in &rows {
        let want = if r[col("tracker")] == "phase" {
            "consistency check"
        } else {
            "independent"
        };
        assert_eq!(r[col("role")], want);
    }
    let closest = md
        .lines()
        .find(|l| l.starts_with("Closest to faithful"))
        .expect("a closest-to-faithful line");
    assert!(
        closest.contains("independent") && closest.contains("/ klt"),
        "{closest}"
    );
    let findings = md
        .split("## Findings")
        .nth(1)
        .and_then(|f| f.lines().skip(1).find(|l| !l.trim().is_empty()))
        .unwrap();
    assert!(
        findings.contains("closest to faithful magnification is klt"),
        "{findings}"
    );
    assert!(!findings.contains("-0 %"), "{findings}");
    assert!(findings.contains("consistency"), "{findings}");
    assert!(md.contains("| phase (consistency check) |"), "{md}");
    let fits = std::fs::read_to_string(out.join("fits.csv")).unwrap();
    assert!(fits.lines().next().unwrap().ends_with(",role"), "{fits}");
}
