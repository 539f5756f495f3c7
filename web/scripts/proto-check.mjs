// Fails when src/gen is stale: regenerates the TypeScript from ../proto into a temp dir and compares it.
import { execFileSync } from "node:child_process";
import { mkdtempSync, readdirSync, readFileSync, rmSync, statSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, relative } from "node:path";

const here = new URL("..", import.meta.url).pathname;
const tmp = mkdtempSync(join(tmpdir(), "neckhead-proto-"));
const files = (root) => {
  const out = [];
  const walk = (dir) => {
    for (const name of readdirSync(dir)) {
      const p = join(dir, name);
      if (statSync(p).isDirectory()) walk(p);
      else out.push(relative(root, p));
    }
  };
  walk(root);
  return out.sort();
};
try {
  execFileSync(join(here, "node_modules/.bin/buf"), ["generate", "--template", "buf.gen.yaml", "-o", tmp],
    { cwd: here, stdio: "inherit" });
  const fresh = join(tmp, "src/gen");
  const committed = join(here, "src/gen");
  const a = files(fresh), b = files(committed);
  const problems = [];
  for (const f of new Set([...a, ...b])) {
    if (!a.includes(f)) problems.push(`extra (not generated): src/gen/${f}`);
    else if (!b.includes(f)) problems.push(`missing: src/gen/${f}`);
    else if (!readFileSync(join(fresh, f)).equals(readFileSync(join(committed, f)))) problems.push(`stale: src/gen/${f}`);
  }
  if (problems.length) {
    console.error(`src/gen is out of date with ../proto (run \`npm run proto\`):\n  ${problems.join("\n  ")}`);
    process.exit(1);
  }
  console.log(`src/gen is up to date with ../proto (${a.length} file${a.length === 1 ? "" : "s"})`);
} finally {
  rmSync(tmp, { recursive: true, force: true });
}
