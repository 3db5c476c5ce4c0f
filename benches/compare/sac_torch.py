# The PyTorch side of `cargo bench --bench sac`: a CleanRL-style SAC update (sac_continuous_action.py)
# at the same sizes: ieee33 observation 113, 8 actions, 3 x 256 ReLU, batch 256, twin critics
# and targets, actor every second update, tau 5e-3, fixed alpha 0.04, eight batches in turn.
# Not part of the build or the tests; needs `pip install torch`.
# Usage: python3 benches/compare/sac_torch.py THREADS [OBS]
import sys, time, math
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(int(sys.argv[1]))
OBS = int(sys.argv[2]) if len(sys.argv) > 2 else 113
ACT, H, B = 8, 256, 256
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def mlp(i, o):
    return nn.Sequential(nn.Linear(i, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, o))


class Actor(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = mlp(OBS, 2 * ACT)

    def get_action(self, x):
        out = self.net(x)
        mean, log_std = out[:, :ACT], torch.tanh(out[:, ACT:])
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        std = log_std.exp()
        normal = torch.distributions.Normal(mean, std)
        x_t = normal.rsample()
        y_t = torch.tanh(x_t)
        log_prob = normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)
        return y_t, log_prob.sum(1, keepdim=True)


actor = Actor()
q1, q2 = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
q1t, q2t = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
q1t.load_state_dict(q1.state_dict())
q2t.load_state_dict(q2.state_dict())
q_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=1e-3)
a_opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
alpha, gamma, tau = 0.04, 0.99, 5e-3

BATCHES = [
    (torch.rand(B, OBS) * 2 - 1, torch.rand(B, ACT) * 2 - 1, -torch.rand(B, 1),
     torch.rand(B, OBS) * 2 - 1, (torch.rand(B, 1) < 0.01).float())
    for _ in range(8)
]


def update(step):
    obs, act, rew, nobs, done = BATCHES[step % len(BATCHES)]
    with torch.no_grad():
        na, nlp = actor.get_action(nobs)
        sa = torch.cat([nobs, na], 1)
        m = torch.min(q1t(sa), q2t(sa)) - alpha * nlp
        y = rew + (1 - done) * gamma * m
    sa = torch.cat([obs, act], 1)
    qf_loss = F.mse_loss(q1(sa), y) + F.mse_loss(q2(sa), y)
    q_opt.zero_grad()
    qf_loss.backward()
    q_opt.step()
    if step % 2 == 0:
        pi, lp = actor.get_action(obs)
        spi = torch.cat([obs, pi], 1)
        a_loss = (alpha * lp - torch.min(q1(spi), q2(spi))).mean()
        a_opt.zero_grad()
        a_loss.backward()
        a_opt.step()
    with torch.no_grad():
        for net, tgt in ((q1, q1t), (q2, q2t)):
            for p, tp in zip(net.parameters(), tgt.parameters()):
                tp.data.mul_(1 - tau).add_(tau * p.data)


for s in range(50):
    update(s)
best = 0.0
for rep in range(5):
    n = 200
    t0 = time.perf_counter()
    for s in range(n):
        update(s)
    best = max(best, n / (time.perf_counter() - t0))
print(f"torch {torch.__version__} threads {torch.get_num_threads()}: {best:.1f} updates/s (best of 5 x 200)")

# Single-observation policy inference (deterministic), like the env loop.
x = BATCHES[0][0][:1]
with torch.no_grad():
    for _ in range(200):
        torch.tanh(actor.net(x)[:, :ACT])
    t0 = time.perf_counter()
    for _ in range(2000):
        torch.tanh(actor.net(x)[:, :ACT])
    print(f"inference one observation: {(time.perf_counter() - t0) / 2000 * 1e6:.1f} us")
