# rl2's runner for SCIP through pyscipopt: reads an LP or MPS file, optimizes under a
# time limit, writes the best solution (if any) and a JSON result. Run by rl2 as
#   python3 -c <this file> PROBLEM SOLUTION_OUT RESULT_JSON TIME_LIMIT_S PARAMS_JSON
# PARAMS_JSON is an object of SCIP parameters, e.g. {"propagating/obbt/freq": -1}.
# Every outcome, including failures, ends in RESULT_JSON so rl2 can say what happened.
import json
import sys
import time

problem, sol_out, result_out, time_limit = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
params = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}


def finish(result):
    with open(result_out + ".tmp", "w") as f:
        json.dump(result, f)
    import os
    os.replace(result_out + ".tmp", result_out)
    sys.exit(0)


try:
    import pyscipopt
except Exception as e:  # ImportError, or a broken install
    finish({"error": "import", "message": "%s: %s" % (type(e).__name__, e)})

m = pyscipopt.Model()
version = "SCIP %d.%d.%d via pyscipopt %s" % (
    m.getMajorVersion(), m.getMinorVersion(), m.getTechVersion(), pyscipopt.__version__)
try:
    m.readProblem(problem)
except Exception as e:
    finish({"error": "read", "message": "%s: %s" % (type(e).__name__, e), "solver": version})
m.setParam("limits/time", time_limit)
for name, value in params.items():
    try:
        m.setParam(name, value)
    except Exception as e:
        finish({"error": "param", "message": "parameter %s = %r: %s" % (name, value, e), "solver": version})
sizes = {"n_vars": m.getNVars(), "n_binaries": m.getNBinVars(), "n_conss": m.getNConss()}
t0 = time.time()
m.optimize()
solve_time = time.time() - t0
result = dict(sizes)
result.update({
    "solver": version,
    "status": m.getStatus(),
    "n_solutions": m.getNSols(),
    "solve_time_s": solve_time,
    "n_nodes": m.getNTotalNodes(),
})
if m.getNSols() > 0:
    m.writeBestSol(sol_out)
    result["objective"] = m.getObjVal()
    result["dual_bound"] = m.getDualbound()
    result["gap"] = m.getGap()
m.printStatistics()  # into the log, for whoever wants to see where the time went
sys.stdout.flush()
finish(result)
