"""The learned scalars of a model file (the map gate, the residual gain and
base weight): `python3 benchmarks/train-gated/gate.py MODEL.safetensors`."""
import json,struct,sys
f=open(sys.argv[1],'rb'); n=struct.unpack('<Q',f.read(8))[0]; h=json.loads(f.read(n)); base=8+n
for k in ['map_gate','residual.gain','residual.log_base_weight']:
    if k in h:
        a,b=h[k]['data_offsets']; f.seek(base+a); print(k, struct.unpack('<f',f.read(4))[0])
