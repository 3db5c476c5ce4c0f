function mpc = case22
%CASE22  Power flow data for 22 bus distribution system from Raju, et al
%   Please see CASEFORMAT for details on the case file format.
%
%   Data from ...
%       M. Ramalinga Raju, K.V.S. Ramachandra Murthy, K. Ravindra,
%       Direct search algorithm for capacitive compensation in radial
%       distribution systems, International Journal of Electrical Power &
%       Energy Systems, Volume 42, Issue 1, November 2012, Pages 24-30
%       https://doi.org/10.1016/j.ijepes.2012.03.006
%
%   Represents "a small portion of agricultural distribution of Eastern
%   Power Distribution system in India."
%
%   Modifications:
%     v2 - 2020-09-30 (RDZ, based on contrib by Houssem Bouchekara, et al)
%         - Move branch 4--9 from row 8 to row 5 to match original order.
%         - Added code for explicit conversion of loads from kW to MW and
%           branch parameters from Ohms to p.u.
%         - Bus 1 Vmin = Vmax = 1.0
%         - Gen Qmin, Qmax, Pmax magnitudes set to 10 (instead of 999)
%         - Branch flow limits disabled, i.e. set to 0 (instead of 999)
%         - Add gen cost.
%         - Change baseMVA to 1 MVA.
%
%   rl2: converted to plain data from MATPOWER's case22.m
%   (source: /work/shared/data/matpower/, from the MATPOWER distribution; license in
%   LICENSE-MATPOWER in rl2's cases/ directory) by tools/convert_matpower.py,
%   which applied the MATLAB conversion statements at the end of the original
%   file once and dropped them:
%     r, x: ohms / (Vbase^2/Sbase) with Vbase = bus(1,BASE_KV) = 11 kV,
%           Sbase = baseMVA = 1 MVA (Zbase = 121 ohm)
%     Pd, Qd: kW, kVAr / 1e3 -> MW, MVAr
%   So every value below is MW, MVAr and per unit on baseMVA; no code follows the data.

%% MATPOWER Case Format : Version 2
mpc.version = '2';

%%-----  Power Flow Data  -----%%
%% system MVA base
mpc.baseMVA = 1;

%% bus data
%	bus_i	type	Pd	Qd	Gs	Bs	area	Vm	Va	baseKV	zone	Vmax	Vmin
mpc.bus = [
	1	3	0	0	0	0	1	1	0	11	1	1	1;
	2	1	0.01678	0.02091	0	0	1	1	0	11	1	1.1	0.9;
	3	1	0.01678	0.02091	0	0	1	1	0	11	1	1.1	0.9;
	4	1	0.0338	0.03732	0	0	1	1	0	11	1	1.1	0.9;
	5	1	0.01456	0.01252	0	0	1	1	0	11	1	1.1	0.9;
	6	1	0.010490000000000001	0.01421	0	0	1	1	0	11	1	1.1	0.9;
	7	1	0.008820999999999999	0.01166	0	0	1	1	0	11	1	1.1	0.9;
	8	1	0.01435	0.01859	0	0	1	1	0	11	1	1.1	0.9;
	9	1	0.019309999999999997	0.02587	0	0	1	1	0	11	1	1.1	0.9;
	10	1	0.01435	0.01859	0	0	1	1	0	11	1	1.1	0.9;
	11	1	0.01627	0.01948	0	0	1	1	0	11	1	1.1	0.9;
	12	1	0.01627	0.01948	0	0	1	1	0	11	1	1.1	0.9;
	13	1	0.08213	0.07165	0	0	1	1	0	11	1	1.1	0.9;
	14	1	0.03471	0.03012	0	0	1	1	0	11	1	1.1	0.9;
	15	1	0.03471	0.03012	0	0	1	1	0	11	1	1.1	0.9;
	16	1	0.08031	0.07012	0	0	1	1	0	11	1	1.1	0.9;
	17	1	0.04962	0.04782	0	0	1	1	0	11	1	1.1	0.9;
	18	1	0.04962	0.04782	0	0	1	1	0	11	1	1.1	0.9;
	19	1	0.04377	0.03893	0	0	1	1	0	11	1	1.1	0.9;
	20	1	0.03732	0.03596	0	0	1	1	0	11	1	1.1	0.9;
	21	1	0.03732	0.03596	0	0	1	1	0	11	1	1.1	0.9;
	22	1	0.03102	0.02936	0	0	1	1	0	11	1	1.1	0.9;
];

%% generator data
%	bus	Pg	Qg	Qmax	Qmin	Vg	mBase	status	Pmax	Pmin	Pc1	Pc2	Qc1min	Qc1max	Qc2min	Qc2max	ramp_agc	ramp_10	ramp_30	ramp_q	apf
mpc.gen = [
	1	0	0	10	-10	1	100	1	10	0	0	0	0	0	0	0	0	0	0	0	0;
];

%% branch data
%	fbus	tbus	r	x	b	rateA	rateB	rateC	ratio	angle	status	angmin	angmax
mpc.branch = [
	1	2	0.003028099173553719	0.0014933884297520662	0	0	0	0	0	0	1	-360	360;
	2	3	0.0004520661157024793	0.0002330578512396694	0	0	0	0	0	0	1	-360	360;
	2	4	0.004476033057851239	0.00230495867768595	0	0	0	0	0	0	1	-360	360;
	4	5	0.0015950413223140495	0.0008181818181818183	0	0	0	0	0	0	1	-360	360;
	4	9	0.006141322314049587	0.0031628099173553717	0	0	0	0	0	0	1	-360	360;
	5	6	0.010834710743801653	0.005580165289256199	0	0	0	0	0	0	1	-360	360;
	6	7	0.0004942148760330578	0.00025454545454545456	0	0	0	0	0	0	1	-360	360;
	6	8	0.0024008264462809918	0.0012363636363636364	0	0	0	0	0	0	1	-360	360;
	9	10	0.0004520661157024793	0.0002330578512396694	0	0	0	0	0	0	1	-360	360;
	9	11	0.0055785123966942156	0.0028768595041322315	0	0	0	0	0	0	1	-360	360;
	11	12	0.0004520661157024793	0.0002330578512396694	0	0	0	0	0	0	1	-360	360;
	11	13	0.0032578512396694214	0.0016776859504132233	0	0	0	0	0	0	1	-360	360;
	13	14	0.008644628099173554	0.004452892561983471	0	0	0	0	0	0	1	-360	360;
	14	15	0.0001818181818181818	9.586776859504131e-05	0	0	0	0	0	0	1	-360	360;
	14	16	0.0004520661157024793	0.0002330578512396694	0	0	0	0	0	0	1	-360	360;
	16	17	0.0026545454545454546	0.0013669421487603306	0	0	0	0	0	0	1	-360	360;
	17	18	0.000784297520661157	0.000403305785123967	0	0	0	0	0	0	1	-360	360;
	17	19	0.004743801652892562	0.0024454545454545454	0	0	0	0	0	0	1	-360	360;
	19	20	0.0010677685950413224	0.0005454545454545455	0	0	0	0	0	0	1	-360	360;
	20	21	0.0007198347107438016	0.00037190082644628097	0	0	0	0	0	0	1	-360	360;
	20	22	0.004404132231404959	0.002267768595041322	0	0	0	0	0	0	1	-360	360;
];

%%-----  OPF Data  -----%%
%% generator cost data
%	1	startup	shutdown	n	x1	y1	...	xn	yn
%	2	startup	shutdown	n	c(n-1)	...	c0
mpc.gencost = [
	2	0	0	3	0	20	0;
];
