// The pose-mode renderer: three.js draws the catalog's glTF shoe at the poses the
// server returns, over the live video, with leg-mask occlusion.
//
// Space: the scene is the OpenGL camera space (the camera sits at the origin with an
// identity matrix), so an object's matrix is the full modelview: Shoe.gl_modelview (moved
// to display time) times ModelMatrix (pose_math.js). The projection is Shoe.gl_projection
// and the viewport is the whole drawing buffer, which has the sent frame's aspect.
// A mirrored model matrix (a shoe of the other side than the file's) has a negative
// determinant; three.js then flips the front face itself (WebGLRenderer renderObject:
// frontFaceCW), so culling stays right.
import {
  AlwaysDepth,
  Box3,
  Camera,
  CanvasTexture,
  DataTexture,
  DirectionalLight,
  Group,
  HemisphereLight,
  LinearFilter,
  Mesh,
  MeshBasicMaterial,
  PlaneGeometry,
  RedFormat,
  Scene,
  ShaderMaterial,
  UnsignedByteType,
  WebGLRenderer,
} from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

// Writes depth at the near plane (window depth 0) where the leg mask is 1 and nothing
// elsewhere, and no colour: shoe fragments behind the leg then fail the depth test.
const OCCLUDER_VERTEX = `
varying vec2 vUv;
void main() {
  vUv = vec2(uv.x, 1.0 - uv.y);  // mask row 0 is the top of the frame
  gl_Position = vec4(position.xy, -1.0, 1.0);
}`;
const OCCLUDER_FRAGMENT = `
uniform sampler2D mask;
varying vec2 vUv;
void main() {
  if (texture2D(mask, vUv).r < 0.5) discard;
  gl_FragColor = vec4(0.0);
}`;

function shadowTexture() {
  const c = document.createElement('canvas');
  c.width = c.height = 64;
  const g = c.getContext('2d');
  const grad = g.createRadialGradient(32, 32, 0, 32, 32, 32);
  grad.addColorStop(0, 'rgba(0,0,0,0.55)');
  grad.addColorStop(0.6, 'rgba(0,0,0,0.25)');
  grad.addColorStop(1, 'rgba(0,0,0,0)');
  g.fillStyle = grad;
  g.fillRect(0, 0, 64, 64);
  return new CanvasTexture(c);
}

export class ShoeRenderer {
  // Throws when WebGL 2 is unavailable.
  constructor(canvas, { shadow = true, antialias = true } = {}) {
    this.renderer = new WebGLRenderer({ canvas, alpha: true, antialias, powerPreference: 'default' });
    this.renderer.setPixelRatio(1);
    this.renderer.setClearColor(0x000000, 0);
    this.scene = new Scene();
    this.camera = new Camera();
    this.camera.matrixAutoUpdate = false;
    this.scene.add(new HemisphereLight(0xffffff, 0x4a4a4a, 2.2));
    const sun = new DirectionalLight(0xffffff, 1.8);
    sun.position.set(0.3, 1, 0.7);
    this.scene.add(sun);

    this.maskTexture = null;
    this.occluderMaterial = new ShaderMaterial({
      vertexShader: OCCLUDER_VERTEX,
      fragmentShader: OCCLUDER_FRAGMENT,
      uniforms: { mask: { value: null } },
      colorWrite: false,
      depthWrite: true,
      depthTest: true,  // GL writes no depth while the depth test is off: test with ALWAYS instead
      depthFunc: AlwaysDepth,
    });
    this.occluder = new Mesh(new PlaneGeometry(2, 2), this.occluderMaterial);
    this.occluder.frustumCulled = false;
    this.occluder.renderOrder = -1;
    this.occluder.visible = false;
    this.scene.add(this.occluder);

    this.shadow = shadow;
    this.shadowMap = shadow ? shadowTexture() : null;
    this.loader = new GLTFLoader();
    this.models = new Map();  // modelUrl -> Promise<model>
    this.model = null;        // {url, gltf, template, variants, footprint}
    this.slots = [];          // one Group per drawn shoe
    this.loadToken = 0;
  }

  setSize(width, height) {
    const c = this.renderer.domElement;
    if (c.width !== width || c.height !== height) this.renderer.setSize(width, height, false);
  }

  loadModel(url) {
    let p = this.models.get(url);
    if (!p) {
      p = this.loader.loadAsync(url).then((gltf) => {
        const template = gltf.scene;
        const ext = gltf.parser.json.extensions && gltf.parser.json.extensions.KHR_materials_variants;
        const variants = ext && Array.isArray(ext.variants) ? ext.variants.map((v) => String(v.name || '')) : [];
        const originals = new Map();
        template.traverse((o) => {
          if (o.isMesh) originals.set(o, o.material);
        });
        const box = new Box3().setFromObject(template);
        return { url, gltf, template, variants, originals, box, variant: null };
      });
      p.catch(() => this.models.delete(url));
      this.models.set(url, p);
    }
    return p;
  }

  // Applies the KHR_materials_variants variant with the first of `names` the file has
  // (case-insensitive; none: the file's default materials) to the model's template, as
  // three.js's webgl_loader_gltf_variants example does: per primitive, the mapping whose
  // variants include that index names the material, loaded through the parser (cached).
  async applyVariant(model, names) {
    const lower = model.variants.map((v) => v.toLowerCase());
    let index = -1;
    for (const n of names || []) if (index < 0) index = lower.indexOf(String(n).toLowerCase());
    const parser = model.gltf.parser;
    const jobs = [];
    model.template.traverse((o) => {
      if (!o.isMesh) return;
      const ext = o.userData.gltfExtensions && o.userData.gltfExtensions.KHR_materials_variants;
      const mapping = index >= 0 && ext && Array.isArray(ext.mappings) ? ext.mappings.find((m) => m.variants && m.variants.includes(index)) : null;
      if (!mapping) {
        o.material = model.originals.get(o) || o.material;
        return;
      }
      jobs.push(
        parser.getDependency('material', mapping.material).then((material) => {
          o.material = material;
          parser.assignFinalMaterial(o);
        }),
      );
    });
    await Promise.all(jobs);
    model.variant = index >= 0 ? model.variants[index] : null;
  }

  // Loads (or reuses) the asset's model with the variant (candidate names, see
  // applyVariant) and makes it the drawn one.
  // Resolves to the variant applied (null: the default materials).
  async setAsset(url, variantNames) {
    const token = ++this.loadToken;
    const model = await this.loadModel(url);
    // One variant change at a time per model, in the order asked.
    const job = (model.busy || Promise.resolve()).then(() => this.applyVariant(model, variantNames));
    model.busy = job.catch(() => {});
    await job;
    if (token !== this.loadToken) return model.variant;
    this.model = model;
    this.rebuildSlots();
    return model.variant;
  }

  rebuildSlots() {
    for (const slot of this.slots) {
      this.scene.remove(slot);
      for (const child of slot.children) {
        if (!child.userData.vtonShadow) continue;
        child.geometry.dispose();
        child.material.dispose();
      }
    }
    this.slots = [];
  }

  slot(i) {
    while (this.slots.length <= i) {
      const g = new Group();
      g.matrixAutoUpdate = false;
      g.visible = false;
      g.add(this.model.template.clone(true));
      if (this.shadow && !this.model.box.isEmpty()) g.add(this.shadowMesh(this.model.box));
      this.scene.add(g);
      this.slots.push(g);
    }
    return this.slots[i];
  }

  // A soft blob under the sole: a plane at the bottom of the model's box (asset space).
  shadowMesh(box) {
    const sx = (box.max.x - box.min.x) * 1.15;
    const sz = (box.max.z - box.min.z) * 1.5;
    const geometry = new PlaneGeometry(sx, sz);
    geometry.rotateX(-Math.PI / 2);
    geometry.translate((box.min.x + box.max.x) / 2, box.min.y + 0.0015 * (box.max.y - box.min.y), (box.min.z + box.max.z) / 2);
    const m = new Mesh(geometry, new MeshBasicMaterial({ map: this.shadowMap, transparent: true, depthWrite: false }));
    m.userData.vtonShadow = true;
    m.renderOrder = 1;
    return m;
  }

  // The leg mask in frame pixels (Uint8Array, 0 / 255, row 0 at the top) or null.
  setMask(mask) {
    if (!mask) {
      this.occluder.visible = false;
      return;
    }
    let t = this.maskTexture;
    if (!t || t.image.width !== mask.width || t.image.height !== mask.height) {
      if (t) t.dispose();
      t = new DataTexture(mask.data, mask.width, mask.height, RedFormat, UnsignedByteType);
      t.minFilter = t.magFilter = LinearFilter;
      t.generateMipmaps = false;
      t.unpackAlignment = 1;
      this.maskTexture = t;
      this.occluderMaterial.uniforms.mask.value = t;
    } else {
      t.image.data = mask.data;
    }
    t.needsUpdate = true;
    this.occluder.visible = true;
  }

  // Draws the shoes: objectMatrices (16 numbers each, column-major), with projection.
  // Returns how many were drawn (0 while the model is loading).
  draw(objectMatrices, projection) {
    const n = this.model && projection ? objectMatrices.length : 0;
    for (let i = 0; i < n; i++) {
      const g = this.slot(i);
      g.matrix.fromArray(objectMatrices[i]);
      g.matrixWorldNeedsUpdate = true;
      g.visible = true;
    }
    for (let i = n; i < this.slots.length; i++) this.slots[i].visible = false;
    if (n) {
      this.camera.projectionMatrix.fromArray(projection);
      this.camera.projectionMatrixInverse.copy(this.camera.projectionMatrix).invert();
    } else {
      this.occluder.visible = false;
    }
    this.renderer.render(this.scene, this.camera);
    return n;
  }
}
