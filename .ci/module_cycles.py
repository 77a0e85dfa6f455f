"""Module pairs that import each other, per crate: a sibling module pair
(same parent) where each file tree references the other (crate::a::..., super::b)."""
import re, os, sys, itertools
def modpath(root, f):
    rel = os.path.relpath(f, root)[:-3].split(os.sep)
    if rel[-1] in ('mod', 'lib'): rel = rel[:-1]
    return rel
def strip_tests(text):
    i = text.find('#[cfg(test)]')
    return text if i < 0 else text[:i]
bad = 0
for root in sys.argv[1:]:
    refs = {}
    for d, _, fs in os.walk(root):
        for fn in fs:
            if not fn.endswith('.rs'): continue
            f = os.path.join(d, fn); mp = tuple(modpath(root, f))
            t = strip_tests(open(f).read())
            t = re.sub(r'//[^\n]*', '', t)
            out = set()
            for m in re.finditer(r'crate::((?:[a-z_][a-z0-9_]*::)*[A-Za-z_][A-Za-z0-9_]*)', t):
                out.add(tuple(m.group(1).split('::')))
            parent = mp if fn in ('mod.rs', 'lib.rs') else mp[:-1]
            for m in re.finditer(r'\bsuper::((?:[a-z_][a-z0-9_]*::)*[A-Za-z_][A-Za-z0-9_]*)', t):
                out.add(tuple(parent[:-1]) + tuple(m.group(1).split('::')) if fn in ('mod.rs',) else tuple(mp[:-1]) + tuple(m.group(1).split('::')))
            refs[mp] = out
    mods = set(refs)
    def refers(a, b):
        # does any module under a reference b or anything under b
        for m, out in refs.items():
            if m[:len(a)] != a: continue
            for r in out:
                if r[:len(b)] == b: return True
        return False
    for a, b in itertools.combinations(sorted(mods), 2):
        if len(a) != len(b) or a[:-1] != b[:-1]: continue
        if refers(a, b) and refers(b, a):
            print(f"{root}: {'::'.join(a)} <-> {'::'.join(b)}"); bad += 1
sys.exit(1 if bad else 0)
